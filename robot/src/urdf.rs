//! URDF import: plain URDF (or plain URDF inside a xacro wrapper, as Baxter's `baxter_base.urdf.xacro`) to a
//! [`RobotDescription`].
//!
//! Only `<link>` and `<joint>` elements directly under `<robot>` are read. `xacro:*` elements are skipped with a
//! warning (their defaults in Baxter's file add nothing), but a `${...}` or `$(...)` expression in a link or joint
//! is an error: such a file needs `xacro` run on it first. Mesh collisions are replaced by the primitives of a
//! [`CollisionExtras`] file (the built-in one is Baxter's torso, pedestal and electric gripper), or dropped with a
//! warning. Pairs of colliders that touch at every sampled in-limit configuration are found here, by sampling, and
//! written into the description.

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::{Path, PathBuf};

use drape_core::Arm;
use nalgebra::{Isometry3, Vector3};
use serde::{Deserialize, Serialize};

use crate::description::{
    ArmDescription, Body, ChainLink, Collider, DisabledReason, Geometry, JointDescription, JointKind, Limits, Origin,
    RobotDescription,
};

/// The built-in collision extras: Baxter's torso and pedestal boxes and the electric gripper.
pub const BAXTER_COLLISION_EXTRAS_RON: &str = include_str!("../baxter_collision.ron");

/// Sampled configurations per arm when looking for always-touching pairs.
pub const TOUCH_SAMPLES: usize = 2000;
/// Seed of that sampling (fixed, so that a re-import reproduces the committed file).
pub const TOUCH_SEED: u64 = 0xba57e5;
/// Pairs within one arm that touch in at least this share of the samples are not checked either: on Baxter they
/// are links one short knuckle apart (around s1, e1, w1) whose URDF cylinders overlap at the joint, a modelling
/// artefact (the real housings clear each other over the whole range), and checking them would flag a fifth to
/// two thirds of all configurations, the untucked home pose included.
pub const OFTEN_TOUCHING: f64 = 0.2;

/// Primitives replacing a link's mesh collision.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MeshSubstitute {
    /// The link whose mesh collision is replaced.
    pub link: String,
    /// The primitives, in the link's frame.
    pub colliders: Vec<Collider>,
}

/// Extra geometry attached to a link (an end effector the URDF does not hold).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Attachment {
    /// The link it is fixed to.
    pub parent: String,
    /// The primitives, in the parent's frame.
    pub colliders: Vec<Collider>,
}

/// Collision geometry to add to a URDF on import.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct CollisionExtras {
    /// Replacements for mesh collisions.
    pub mesh_substitutes: Vec<MeshSubstitute>,
    /// Additions.
    pub attachments: Vec<Attachment>,
}

impl CollisionExtras {
    /// The built-in Baxter extras.
    pub fn baxter() -> CollisionExtras {
        CollisionExtras::from_ron(BAXTER_COLLISION_EXTRAS_RON, Path::new("robot/baxter_collision.ron"))
            .expect("the built-in collision extras are valid")
    }

    /// Parses extras RON; `path` is only used in messages.
    pub fn from_ron(text: &str, path: &Path) -> Result<CollisionExtras, UrdfError> {
        ron::from_str(text).map_err(|e| UrdfError::Extras { path: path.to_path_buf(), message: e.to_string() })
    }
}

/// What to import.
#[derive(Debug, Clone, PartialEq)]
pub struct ImportOptions {
    /// The root link (`base`).
    pub base: String,
    /// The tip link of each arm (`left_hand`, `right_hand`); each must name `left` or `right`.
    pub tips: Vec<String>,
    /// Tip to gripper frame along the tip's z, metres.
    pub tool_offset: f64,
    /// Geometry to substitute and add.
    pub extras: CollisionExtras,
}

impl ImportOptions {
    /// Baxter's: `base` to `left_hand` and `right_hand`, 0.1577 m tool, the built-in extras.
    pub fn baxter() -> ImportOptions {
        ImportOptions {
            base: "base".into(),
            tips: vec!["left_hand".into(), "right_hand".into()],
            tool_offset: crate::description::EXTENDED_FINGERS_OFFSET,
            extras: CollisionExtras::baxter(),
        }
    }
}

/// A description and what the importer left out.
#[derive(Debug, Clone)]
pub struct Imported {
    /// The description.
    pub description: RobotDescription,
    /// Things skipped or assumed, for people.
    pub warnings: Vec<String>,
}

/// A URDF that cannot be imported.
#[derive(Debug, thiserror::Error)]
pub enum UrdfError {
    /// Unreadable file.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// Not well-formed XML.
    #[error("{path} is not well-formed XML: {message}")]
    Xml {
        /// The file.
        path: PathBuf,
        /// The parser's message with line and column.
        message: String,
    },
    /// Well-formed XML, not a usable URDF.
    #[error("{}{}: {message}", path.display(), if *line > 0 { format!(":{line}") } else { String::new() })]
    Invalid {
        /// The file.
        path: PathBuf,
        /// Line of the element at fault (1-based; 0 when it is about the whole file).
        line: u32,
        /// What is wrong and what to change.
        message: String,
    },
    /// A collision extras file that cannot be used.
    #[error("collision extras {path}: {message}")]
    Extras {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
}

#[derive(Debug, Clone)]
struct UJoint {
    name: String,
    kind: String,
    origin: Origin,
    parent: String,
    child: String,
    axis: [f64; 3],
    limits: Option<Limits>,
    line: u32,
}

#[derive(Debug, Clone)]
enum UGeom {
    Prim(Geometry),
    Mesh(String),
}

#[derive(Debug, Clone)]
struct ULink {
    collisions: Vec<(Origin, UGeom)>,
}

/// Reads a URDF file and imports it (see [`import_str`]).
pub fn import_file(path: &Path, opts: &ImportOptions) -> Result<Imported, UrdfError> {
    let text = std::fs::read_to_string(path).map_err(|source| UrdfError::Io { path: path.to_path_buf(), source })?;
    import_str(&text, path, opts)
}

/// Imports URDF text; `path` names it in messages and in the description's `generated_from`.
pub fn import_str(text: &str, path: &Path, opts: &ImportOptions) -> Result<Imported, UrdfError> {
    let doc = roxmltree::Document::parse(text)
        .map_err(|e| UrdfError::Xml { path: path.to_path_buf(), message: e.to_string() })?;
    let invalid = |line: u32, message: String| UrdfError::Invalid { path: path.to_path_buf(), line, message };
    let line_of = |n: &roxmltree::Node| doc.text_pos_at(n.range().start).row;
    let root = doc.root_element();
    if root.tag_name().name() != "robot" {
        return Err(invalid(line_of(&root), format!("the root element is <{}>, not <robot>", root.tag_name().name())));
    }
    let robot_name = root.attribute("name").unwrap_or("robot").to_string();
    let mut warnings = Vec::new();
    let mut links: BTreeMap<String, ULink> = BTreeMap::new();
    let mut link_order: Vec<String> = Vec::new();
    let mut joints: Vec<UJoint> = Vec::new();
    let mut skipped_xacro = BTreeSet::new();
    for el in root.children().filter(|n| n.is_element()) {
        if el.tag_name().namespace().is_some() {
            skipped_xacro.insert(el.tag_name().name().to_string());
            continue;
        }
        match el.tag_name().name() {
            "link" => {
                let name = req_attr(&el, "name").map_err(|m| invalid(line_of(&el), m))?;
                let link = parse_link(&el).map_err(|m| invalid(line_of(&el), format!("link `{name}`: {m}")))?;
                if links.insert(name.clone(), link).is_some() {
                    return Err(invalid(line_of(&el), format!("link `{name}` is defined twice")));
                }
                link_order.push(name);
            }
            "joint" => {
                let j = parse_joint(&el, line_of(&el)).map_err(|m| invalid(line_of(&el), m))?;
                joints.push(j);
            }
            _ => {}
        }
    }
    if !skipped_xacro.is_empty() {
        let names: Vec<_> = skipped_xacro.into_iter().collect();
        warnings.push(format!("skipped xacro elements ({}); their default arguments add no links", names.join(", ")));
    }
    // The tree: every joint joins two known links, no link has two parents, no cycles.
    let mut parent_of: HashMap<&str, &UJoint> = HashMap::new();
    let mut children: HashMap<&str, Vec<&UJoint>> = HashMap::new();
    for j in &joints {
        for l in [&j.parent, &j.child] {
            if !links.contains_key(l) {
                return Err(invalid(j.line, format!("joint `{}` refers to link `{l}`, which is not defined", j.name)));
            }
        }
        if let Some(other) = parent_of.insert(&j.child, j) {
            return Err(invalid(
                j.line,
                format!(
                    "link `{}` is the child of both `{}` and `{}`: a URDF must be a tree",
                    j.child, other.name, j.name
                ),
            ));
        }
        children.entry(&j.parent).or_default().push(j);
    }
    if !links.contains_key(&opts.base) {
        return Err(invalid(0, format!("the base link `{}` is not defined (pass --base with a link name)", opts.base)));
    }
    let extras = &opts.extras;
    for s in &extras.mesh_substitutes {
        if !links.contains_key(&s.link) {
            return Err(UrdfError::Extras {
                path: PathBuf::from("(collision extras)"),
                message: format!("a mesh substitute is for link `{}`, which the URDF does not define", s.link),
            });
        }
    }
    for a in &extras.attachments {
        if !links.contains_key(&a.parent) {
            return Err(UrdfError::Extras {
                path: PathBuf::from("(collision extras)"),
                message: format!("an attachment is for link `{}`, which the URDF does not define", a.parent),
            });
        }
    }
    // Colliders of one link in its own frame: primitives, substitutes for meshes, attachments.
    let own_colliders = |name: &str, warnings: &mut Vec<String>| -> Vec<Collider> {
        let link = &links[name];
        let mut out = Vec::new();
        let mut had_mesh = false;
        for (origin, g) in &link.collisions {
            match g {
                UGeom::Prim(geometry) => {
                    out.push(Collider { name: name.to_string(), origin: *origin, geometry: *geometry })
                }
                UGeom::Mesh(file) => {
                    had_mesh = true;
                    if !extras.mesh_substitutes.iter().any(|s| s.link == name) {
                        warnings.push(format!(
                            "link `{name}`: mesh collision `{file}` dropped (give primitives in --collision-extras)"
                        ));
                    }
                }
            }
        }
        if had_mesh {
            for s in extras.mesh_substitutes.iter().filter(|s| s.link == name) {
                out.extend(s.colliders.iter().cloned());
            }
        }
        for a in extras.attachments.iter().filter(|a| a.parent == name) {
            out.extend(a.colliders.iter().cloned());
        }
        out
    };
    // The chains.
    let mut chain_links: BTreeSet<String> = BTreeSet::new();
    let mut paths: Vec<(Arm, String, Vec<&UJoint>)> = Vec::new();
    for tip in &opts.tips {
        let side = side_of(tip).ok_or_else(|| {
            invalid(0, format!("cannot tell which arm the tip `{tip}` is: tip names must contain `left` or `right`"))
        })?;
        if paths.iter().any(|(s, _, _)| *s == side) {
            return Err(invalid(0, format!("two tips for the {side} arm: give one --tip per arm")));
        }
        if !links.contains_key(tip) {
            return Err(invalid(0, format!("the tip link `{tip}` is not defined")));
        }
        let mut path = Vec::new();
        let mut at = tip.as_str();
        let mut seen = BTreeSet::new();
        while at != opts.base {
            if !seen.insert(at) {
                return Err(invalid(0, format!("the joints above `{tip}` form a cycle through `{at}`")));
            }
            match parent_of.get(at) {
                Some(j) => {
                    path.push(*j);
                    at = &j.parent;
                }
                None => {
                    return Err(invalid(
                        0,
                        format!(
                            "the tip `{tip}` is not below the base `{}`: its chain ends at the root `{at}`",
                            opts.base
                        ),
                    ));
                }
            }
        }
        path.reverse();
        // Links before the first moving joint (Baxter's torso and arm mount) belong to the base: their geometry is
        // kept with the fixed bodies, once, not with each arm.
        let first_moving = path.iter().position(|j| j.kind != "fixed").unwrap_or(path.len());
        for j in &path[first_moving..] {
            chain_links.insert(j.child.clone());
        }
        paths.push((side, tip.clone(), path));
    }
    // Everything fixed to a link that is not on a chain, gathered into that link's frame.
    fn fixed_descendants<'a>(
        link: &str,
        children: &HashMap<&str, Vec<&'a UJoint>>,
        chain_links: &BTreeSet<String>,
        acc: Isometry3<f64>,
        out: &mut Vec<(String, Isometry3<f64>)>,
        off_chain_moving: &mut Vec<&'a UJoint>,
    ) {
        for j in children.get(link).map(|v| v.as_slice()).unwrap_or(&[]) {
            if chain_links.contains(&j.child) {
                continue;
            }
            if j.kind == "fixed" {
                let t = acc * j.origin.isometry();
                out.push((j.child.clone(), t));
                fixed_descendants(&j.child, children, chain_links, t, out, off_chain_moving);
            } else {
                off_chain_moving.push(j);
            }
        }
    }
    let mut off_chain_moving: Vec<&UJoint> = Vec::new();
    let mut arms = Vec::new();
    for (side, tip, path) in &paths {
        let mut chain = Vec::new();
        for j in path {
            let kind = match j.kind.as_str() {
                "fixed" => JointKind::Fixed,
                "revolute" => JointKind::Revolute {
                    axis: j.axis,
                    limits: j.limits.ok_or_else(|| invalid(j.line, format!("joint `{}` has no <limit>", j.name)))?,
                },
                other => {
                    return Err(invalid(
                        j.line,
                        format!(
                            "joint `{}` on the {side} arm is `{other}`: drape's arms take revolute joints with \
                             limits, and fixed ones",
                            j.name
                        ),
                    ));
                }
            };
            let mut chain_link = ChainLink {
                name: j.child.clone(),
                joint: JointDescription { name: j.name.clone(), origin: j.origin, kind },
                collision: Vec::new(),
            };
            if !chain_links.contains(&j.child) {
                chain.push(chain_link);
                continue;
            }
            let mut collision = own_colliders(&j.child, &mut warnings);
            let mut attached = Vec::new();
            fixed_descendants(
                &j.child,
                &children,
                &chain_links,
                Isometry3::identity(),
                &mut attached,
                &mut off_chain_moving,
            );
            for (name, t) in attached {
                for c in own_colliders(&name, &mut warnings) {
                    collision.push(Collider { origin: compose(&t, &c.origin), ..c });
                }
            }
            chain_link.collision = collision;
            chain.push(chain_link);
        }
        arms.push(ArmDescription { side: *side, tip: tip.clone(), links: chain });
    }
    arms.sort_by_key(|a| a.side);
    // Bodies: links hanging off the base but not on an arm, at joint position zero.
    let mut bodies = Vec::new();
    let mut stack: Vec<(String, Isometry3<f64>)> = vec![(opts.base.clone(), Isometry3::identity())];
    let mut placed: BTreeMap<String, Isometry3<f64>> = BTreeMap::new();
    while let Some((link, t)) = stack.pop() {
        placed.insert(link.clone(), t);
        for j in children.get(link.as_str()).map(|v| v.as_slice()).unwrap_or(&[]) {
            if chain_links.contains(&j.child) {
                continue;
            }
            if j.kind != "fixed" {
                warnings.push(format!(
                    "joint `{}` ({}) is on no arm: the links below it are modelled at position 0",
                    j.name, j.kind
                ));
            }
            stack.push((j.child.clone(), t * j.origin.isometry()));
        }
    }
    for name in &link_order {
        if let Some(t) = placed.get(name) {
            let collision = own_colliders(name, &mut warnings);
            if !collision.is_empty() {
                bodies.push(Body { name: name.clone(), origin: origin_of(t), collision });
            }
        }
    }
    for j in off_chain_moving {
        warnings.push(format!("joint `{}` ({}) hangs off an arm: the links below it are not modelled", j.name, j.kind));
    }
    let tips = opts.tips.iter().map(|t| format!("--tip {t}")).collect::<Vec<_>>().join(" ");
    let file = path.file_name().map(|f| f.to_string_lossy().into_owned()).unwrap_or_default();
    let mut description = RobotDescription {
        name: robot_name,
        generated_from: format!("{file} --base {} {tips} --tool-offset {}", opts.base, opts.tool_offset),
        base: opts.base.clone(),
        tool_offset: opts.tool_offset,
        arms,
        bodies,
        disabled_collisions: Vec::new(),
    };
    description.validate().map_err(|m| invalid(0, m))?;
    description.disabled_collisions =
        crate::collision::find_disabled_pairs(&description, TOUCH_SAMPLES, TOUCH_SEED, OFTEN_TOUCHING)
            .map_err(|m| invalid(0, m))?;
    let count = |r: DisabledReason| description.disabled_collisions.iter().filter(|p| p.reason == r).count();
    let (always, often) = (count(DisabledReason::AlwaysTouching), count(DisabledReason::OftenTouching));
    if always + often > 0 {
        warnings.push(format!(
            "not checked: {always} collider pairs touching in all {TOUCH_SAMPLES} sampled configurations, {often} \
             pairs within an arm touching in at least {:.0}% of them",
            OFTEN_TOUCHING * 100.0
        ));
    }
    warnings.sort();
    warnings.dedup();
    Ok(Imported { description, warnings })
}

fn side_of(tip: &str) -> Option<Arm> {
    let t = tip.to_ascii_lowercase();
    match (t.contains("left"), t.contains("right")) {
        (true, false) => Some(Arm::Left),
        (false, true) => Some(Arm::Right),
        _ => None,
    }
}

fn compose(t: &Isometry3<f64>, o: &Origin) -> Origin {
    if *t == Isometry3::identity() {
        return *o;
    }
    origin_of(&(t * o.isometry()))
}

fn origin_of(t: &Isometry3<f64>) -> Origin {
    let (r, p, y) = t.rotation.euler_angles();
    let clean = |v: f64| if v.abs() < 1e-15 { 0.0 } else { v };
    let xyz = t.translation.vector;
    Origin { xyz: [clean(xyz.x), clean(xyz.y), clean(xyz.z)], rpy: [clean(r), clean(p), clean(y)] }
}

fn req_attr(el: &roxmltree::Node, name: &str) -> Result<String, String> {
    let v = el.attribute(name).ok_or_else(|| format!("<{}> has no `{name}` attribute", el.tag_name().name()))?;
    no_xacro(v)?;
    Ok(v.to_string())
}

fn no_xacro(v: &str) -> Result<(), String> {
    if v.contains("${") || v.contains("$(") {
        Err(format!("`{v}` is a xacro expression: expand the file with xacro first"))
    } else {
        Ok(())
    }
}

fn numbers<const N: usize>(s: &str, what: &str) -> Result<[f64; N], String> {
    no_xacro(s)?;
    let vals: Vec<f64> = s
        .split_whitespace()
        .map(|t| t.parse::<f64>().map_err(|_| format!("{what} `{s}`: `{t}` is not a number")))
        .collect::<Result<_, _>>()?;
    let arr: [f64; N] =
        vals.try_into().map_err(|v: Vec<f64>| format!("{what} `{s}` has {} numbers, not {N}", v.len()))?;
    if arr.iter().any(|v| !v.is_finite()) {
        return Err(format!("{what} `{s}` must be finite"));
    }
    Ok(arr)
}

fn number(el: &roxmltree::Node, name: &str) -> Result<f64, String> {
    let v = req_attr(el, name)?;
    let [x] = numbers::<1>(&v, name)?;
    Ok(x)
}

fn parse_origin(parent: &roxmltree::Node) -> Result<Origin, String> {
    match parent.children().find(|n| n.has_tag_name("origin")) {
        None => Ok(Origin::IDENTITY),
        Some(o) => Ok(Origin {
            xyz: o.attribute("xyz").map(|s| numbers::<3>(s, "xyz")).transpose()?.unwrap_or([0.0; 3]),
            rpy: o.attribute("rpy").map(|s| numbers::<3>(s, "rpy")).transpose()?.unwrap_or([0.0; 3]),
        }),
    }
}

fn parse_link(el: &roxmltree::Node) -> Result<ULink, String> {
    let mut collisions = Vec::new();
    for c in el.children().filter(|n| n.has_tag_name("collision")) {
        let origin = parse_origin(&c)?;
        let geom = c.children().find(|n| n.has_tag_name("geometry")).ok_or("a <collision> has no <geometry>")?;
        let shape = geom.children().find(|n| n.is_element()).ok_or("a <geometry> is empty")?;
        let g = match shape.tag_name().name() {
            "sphere" => UGeom::Prim(Geometry::Sphere { radius: number(&shape, "radius")? }),
            "cylinder" => {
                UGeom::Prim(Geometry::Cylinder { radius: number(&shape, "radius")?, length: number(&shape, "length")? })
            }
            "box" => UGeom::Prim(Geometry::Box { size: numbers::<3>(&req_attr(&shape, "size")?, "size")? }),
            "capsule" => {
                UGeom::Prim(Geometry::Capsule { radius: number(&shape, "radius")?, length: number(&shape, "length")? })
            }
            "mesh" => UGeom::Mesh(shape.attribute("filename").unwrap_or("?").to_string()),
            other => return Err(format!("unknown collision geometry <{other}>")),
        };
        collisions.push((origin, g));
    }
    Ok(ULink { collisions })
}

fn parse_joint(el: &roxmltree::Node, line: u32) -> Result<UJoint, String> {
    let name = req_attr(el, "name")?;
    let kind = req_attr(el, "type").map_err(|m| format!("joint `{name}`: {m}"))?;
    let known = ["revolute", "continuous", "prismatic", "fixed", "floating", "planar"];
    if !known.contains(&kind.as_str()) {
        return Err(format!("joint `{name}` has unknown type `{kind}` (expected one of {})", known.join(", ")));
    }
    let ctx = |m: String| format!("joint `{name}`: {m}");
    let link_of = |tag: &str| -> Result<String, String> {
        let n = el.children().find(|n| n.has_tag_name(tag)).ok_or_else(|| format!("joint `{name}` has no <{tag}>"))?;
        req_attr(&n, "link").map_err(ctx)
    };
    let parent = link_of("parent")?;
    let child = link_of("child")?;
    let origin = parse_origin(el).map_err(ctx)?;
    let axis = match el.children().find(|n| n.has_tag_name("axis")) {
        // URDF's default axis is x.
        None => [1.0, 0.0, 0.0],
        Some(a) => numbers::<3>(a.attribute("xyz").unwrap_or("1 0 0"), "axis").map_err(ctx)?,
    };
    let n = Vector3::from(axis).norm();
    if kind != "fixed" && n < 1e-9 {
        return Err(format!("joint `{name}`: the axis is zero"));
    }
    let axis = if kind == "fixed" { axis } else { (Vector3::from(axis) / n).into() };
    let limits = match el.children().find(|n| n.has_tag_name("limit")) {
        None => None,
        Some(l) => {
            let get = |k: &str| -> Result<f64, String> {
                l.attribute(k).map(|v| numbers::<1>(v, k).map(|[x]| x)).transpose().map(|v| v.unwrap_or(0.0))
            };
            Some(Limits {
                lower: get("lower").map_err(ctx)?,
                upper: get("upper").map_err(ctx)?,
                velocity: get("velocity").map_err(ctx)?,
                effort: get("effort").map_err(ctx)?,
            })
        }
    };
    Ok(UJoint { name, kind, origin, parent, child, axis, limits, line })
}

#[cfg(test)]
mod tests {
    use super::*;

    const MINI: &str = r#"<robot name="mini">
  <link name="base"/>
  <link name="left_a"><collision><geometry><cylinder radius="0.05" length="0.2"/></geometry></collision></link>
  <link name="left_b"/><link name="left_c"/><link name="left_d"/><link name="left_e"/><link name="left_f"/>
  <link name="left_g"/><link name="left_hand"/>
  JOINTS
</robot>"#;

    fn mini(joints: &str) -> String {
        MINI.replace("JOINTS", joints)
    }

    fn chain_joints() -> String {
        let names = ["a", "b", "c", "d", "e", "f", "g"];
        let mut s = String::new();
        let mut parent = "base".to_string();
        for n in names {
            s += &format!(
                r#"<joint name="j_{n}" type="revolute"><origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 1 0"/>
                <parent link="{parent}"/><child link="left_{n}"/><limit lower="-1" upper="1" velocity="1" effort="1"/></joint>"#
            );
            parent = format!("left_{n}");
        }
        s += r#"<joint name="hand" type="fixed"><parent link="left_g"/><child link="left_hand"/></joint>"#;
        s
    }

    fn opts() -> ImportOptions {
        ImportOptions {
            base: "base".into(),
            tips: vec!["left_hand".into()],
            tool_offset: 0.1,
            extras: CollisionExtras::default(),
        }
    }

    fn err(text: &str) -> String {
        // Only one arm: validation wants both, so errors before validation are what these tests look at.
        match import_str(text, Path::new("mini.urdf"), &opts()) {
            Ok(_) => panic!("expected an error"),
            Err(e) => e.to_string(),
        }
    }

    #[test]
    fn a_joint_naming_a_missing_link_is_an_error_with_its_line() {
        let text = mini(&chain_joints().replace(r#"<child link="left_c"/>"#, r#"<child link="left_zz"/>"#));
        let e = err(&text);
        assert!(e.contains("left_zz") && e.contains("not defined") && e.starts_with("mini.urdf:"), "{e}");
    }

    #[test]
    fn a_missing_joint_leaves_the_tip_off_the_base() {
        // Drop joint j_d: left_d has no parent, so left_hand's chain ends there instead of at base.
        let joints = chain_joints();
        let start = joints.find(r#"<joint name="j_d""#).unwrap();
        let end = start + joints[start..].find("</joint>").unwrap() + "</joint>".len();
        let broken = mini(&format!("{}{}", &joints[..start], &joints[end..]));
        let e = err(&broken);
        assert!(e.contains("not below the base") && e.contains("left_d"), "{e}");
    }

    #[test]
    fn a_cycle_or_two_parents_is_an_error() {
        let extra = r#"<joint name="loop" type="fixed"><parent link="left_hand"/><child link="left_a"/></joint>"#;
        let e = err(&mini(&(chain_joints() + extra)));
        assert!(e.contains("child of both"), "{e}");
    }

    #[test]
    fn xacro_expressions_and_bad_numbers_are_errors() {
        let e = err(&mini(&chain_joints().replacen("0 0 0.1", "0 0 ${l}", 1)));
        assert!(e.contains("xacro"), "{e}");
        let e = err(&mini(&chain_joints().replacen("0 0 0.1", "0 0 abc", 1)));
        assert!(e.contains("not a number"), "{e}");
        let e = err("<robot><link name=\"base\"></robot>");
        assert!(e.contains("not well-formed"), "{e}");
    }

    #[test]
    fn a_prismatic_joint_on_the_chain_is_refused() {
        let e = err(&mini(&chain_joints().replacen("type=\"revolute\"", "type=\"prismatic\"", 1)));
        assert!(e.contains("prismatic"), "{e}");
    }

    #[test]
    fn a_tip_must_say_its_side() {
        let o = ImportOptions { tips: vec!["hand".into()], ..opts() };
        let e = import_str(&mini(&chain_joints()), Path::new("m.urdf"), &o).unwrap_err().to_string();
        assert!(e.contains("left") && e.contains("right"), "{e}");
    }

    #[test]
    fn a_one_armed_robot_is_read_then_refused_for_its_missing_arm() {
        let e = err(&mini(&chain_joints()));
        assert!(e.contains("`right` arm"), "{e}");
    }
}
