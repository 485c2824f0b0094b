//! Hover, definition, references, document symbols, completion and formatting.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use drape_compiler::Target;
use drape_compiler::ir::{ArmPose, CheckedStrategy, Orientation as IrOrientation};
use drape_compiler::plan::{self, Plan};
use drape_core::Arm;
use drape_grammar::Span;
use drape_grammar::ast::{self, DeclKind, Item};
use drape_grammar::diagnostics::Code;
use lsp_types::{CompletionItem, CompletionItemKind, DocumentSymbol, Location, Position, SymbolKind, TextEdit};

use crate::diagnostics::whole;
use crate::index::{Def, DefKind, FileIndex};
use crate::text::{LineIndex, path_to_uri, word_at};
use crate::workspace::{Document, Workspace};

/// The name at `offset` of a file and what it refers to (the file and declaration).
pub fn symbol_at(ws: &Workspace, path: &Path, index: &FileIndex, offset: usize) -> Option<(Span, PathBuf, Def)> {
    let touches = |s: &Span| s.start <= offset && offset <= s.end;
    if let Some(r) = index.refs.iter().find(|r| touches(&r.span)) {
        let (file, def) = ws.resolve(path, index, &r.name)?;
        return Some((r.span, file, def));
    }
    if let Some(d) = index.defs.iter().find(|d| d.kind.is_named() && touches(&d.name_span)) {
        return Some((d.name_span, crate::text::canon(path), d.clone()));
    }
    for i in &index.imports {
        if let Some((name, span)) = i.names.iter().find(|(_, s)| touches(s)) {
            let module = ws.resolve_module(path, &i.relative_path())?;
            let def = ws.index(&module)?.def(name)?.clone();
            return Some((*span, module, def));
        }
    }
    None
}

/// The module file a `use` path at `offset` names.
pub fn module_at(ws: &Workspace, path: &Path, index: &FileIndex, offset: usize) -> Option<(Span, PathBuf)> {
    let i = index.imports.iter().find(|i| i.path_span.start <= offset && offset <= i.path_span.end)?;
    Some((i.path_span, ws.resolve_module(path, &i.relative_path())?))
}

/// Go to definition.
pub fn definition(ws: &Workspace, path: &Path, doc: &Document, offset: usize) -> Option<Location> {
    if let Some((_, file, def)) = symbol_at(ws, path, &doc.index, offset) {
        let text = ws.text(&file)?;
        let range = LineIndex::new(&text).range(&text, def.name_span);
        return Some(Location { uri: path_to_uri(&file)?, range });
    }
    let (_, module) = module_at(ws, path, &doc.index, offset)?;
    Some(Location { uri: path_to_uri(&module)?, range: Default::default() })
}

/// Every use of the declaration at `offset`, across the library (the declaration itself too when
/// `include_declaration`), in the library's files and the open documents.
pub fn references(
    ws: &Workspace,
    path: &Path,
    doc: &Document,
    offset: usize,
    include_declaration: bool,
) -> Vec<Location> {
    let Some((_, def_file, def)) = symbol_at(ws, path, &doc.index, offset) else { return Vec::new() };
    let mut out = Vec::new();
    let mut files = ws.library_files(path);
    if !files.contains(&def_file) {
        files.push(def_file.clone());
    }
    for file in files {
        let (Some(text), Some(index)) = (ws.text(&file), ws.index(&file)) else { continue };
        let lines = LineIndex::new(&text);
        let Some(uri) = path_to_uri(&file) else { continue };
        let mut spans = Vec::new();
        let refers = |name: &str| {
            ws.resolve(&file, &index, name).is_some_and(|(f, d)| f == def_file && d.name_span == def.name_span)
        };
        for r in index.refs.iter().filter(|r| r.name == def.name) {
            if refers(&r.name) {
                spans.push(r.span);
            }
        }
        for i in &index.imports {
            for (name, span) in i.names.iter().filter(|(n, _)| *n == def.name) {
                if ws.resolve_module(&file, &i.relative_path()).as_ref() == Some(&def_file) {
                    let _ = name;
                    spans.push(*span);
                }
            }
        }
        if include_declaration && file == def_file {
            spans.push(def.name_span);
        }
        spans.sort();
        spans.dedup();
        out.extend(spans.into_iter().map(|s| Location { uri: uri.clone(), range: lines.range(&text, s) }));
    }
    out
}

/// The outline: strategies, routines, poses, consts, tunes, homes and garment blocks.
#[allow(deprecated)] // `DocumentSymbol::deprecated` must be written to build one.
pub fn symbols(doc: &Document) -> Vec<DocumentSymbol> {
    let text = &doc.text;
    doc.index
        .defs
        .iter()
        .map(|d| {
            let kind = match d.kind {
                DefKind::Strategy => SymbolKind::CLASS,
                DefKind::Routine => SymbolKind::FUNCTION,
                DefKind::Pose | DefKind::Home => SymbolKind::VARIABLE,
                DefKind::Const => SymbolKind::CONSTANT,
                DefKind::Tune => SymbolKind::PROPERTY,
                DefKind::Garment => SymbolKind::STRUCT,
            };
            let name = match d.kind {
                DefKind::Strategy => format!("strategy {}", d.name),
                _ => d.name.clone(),
            };
            let children: Vec<DocumentSymbol> = doc
                .index
                .stmts
                .iter()
                .filter(|s| s.parent == d.item)
                .map(|s| DocumentSymbol {
                    name: first_line(text.get(s.span.start..s.span.end).unwrap_or(s.keyword)).to_string(),
                    detail: None,
                    kind: SymbolKind::EVENT,
                    tags: None,
                    deprecated: None,
                    range: doc.lines.range(text, s.span),
                    selection_range: doc.lines.range(text, Span::new(s.span.start, s.span.start + s.keyword.len())),
                    children: None,
                })
                .collect();
            DocumentSymbol {
                name,
                detail: Some(d.kind.keyword().to_string()),
                kind,
                tags: None,
                deprecated: None,
                range: doc.lines.range(text, d.span.join(d.name_span)),
                selection_range: doc.lines.range(text, d.name_span),
                children: (!children.is_empty()).then_some(children),
            }
        })
        .collect()
}

fn first_line(s: &str) -> &str {
    s.lines().next().unwrap_or("").trim_end()
}

/// `drape fmt` of the document: one edit replacing the text, none when it is already formatted;
/// `Err` with the syntax error when it does not parse.
pub fn format(doc: &Document) -> Result<Vec<TextEdit>, String> {
    let formatted = drape_grammar::format(&doc.text).map_err(|e| {
        let p = doc.lines.position(&doc.text, e.span.start);
        format!("cannot format: line {}, column {}: {}", p.line + 1, p.character + 1, e.message)
    })?;
    if formatted == *doc.text {
        return Ok(Vec::new());
    }
    Ok(vec![TextEdit { range: whole(&doc.text, &doc.lines), new_text: formatted }])
}

// ------------------------------------------------------------------------------------------- hover

/// What the server knows about a document beyond its text.
#[derive(Debug, Default, Clone)]
pub struct Analysis {
    /// The strategies of the file that passed the front end (the designed poses of each step).
    pub strategies: Vec<CheckedStrategy>,
    /// The plans of the last kinematic check (joints at each waypoint).
    pub plans: Vec<Plan>,
    /// The document in the report the strategies come from.
    pub file: Option<drape_grammar::diagnostics::FileId>,
}

/// At most this many strategies are described in a statement's hover (a routine of a module is
/// run by every strategy of the library).
const MAX_STRATEGIES: usize = 3;

/// Markdown for hover over `offset`.
pub fn hover(
    ws: &Workspace,
    path: &Path,
    doc: &Document,
    analysis: &Analysis,
    target: Option<&Target>,
    offset: usize,
) -> Option<String> {
    let text = &doc.text;
    // A diagnostic code (in a comment, in a message pasted in): `drape explain`.
    if let Some((_, word)) = word_at(text, offset)
        && word.len() == 5
        && (word.starts_with('E') || word.starts_with('W'))
        && word[1..].bytes().all(|b| b.is_ascii_digit())
        && let Some(code) = Code::lookup(word)
    {
        return Some(explain(code));
    }
    if let Some((_, file, def)) = symbol_at(ws, path, &doc.index, offset) {
        return Some(describe(ws, &file, &def, target));
    }
    if let Some((_, module)) = module_at(ws, path, &doc.index, offset) {
        return Some(format!("module `{}`", module.display()));
    }
    let stmt = doc.index.stmt_at(offset)?;
    step_hover(path, doc, analysis, target, stmt.span)
}

/// `drape explain CODE` as markdown.
pub fn explain(code: Code) -> String {
    let i = code.info();
    let mut s = format!("**{}** `{}` ({})\n\n{}\n\n", i.id, i.name, i.severity.as_str(), i.summary);
    let _ = write!(
        s,
        "**What** {}\n\n**Why** {}\n\n**Example**\n```drape\n{}\n```\n\n**Fix** {}",
        i.what, i.why, i.example, i.fix
    );
    s
}

fn describe(ws: &Workspace, file: &Path, def: &Def, target: Option<&Target>) -> String {
    let text = ws.text(file).unwrap_or_default();
    let source = text.get(def.span.start..def.span.end).unwrap_or("");
    let shown: String = match def.kind {
        DefKind::Routine | DefKind::Strategy | DefKind::Garment => {
            first_line(source).trim_end_matches('{').trim_end().to_string()
        }
        _ => source.lines().take(6).collect::<Vec<_>>().join("\n"),
    };
    let mut s = format!("```drape\n{shown}\n```\n");
    if !def.docs.is_empty() {
        let _ = write!(s, "\n{}\n", def.docs);
    }
    let index = ws.index(file);
    let decl = index.as_ref().and_then(|ix| ix.ast.as_ref()).and_then(|a| match &a.items.get(def.item)?.node {
        Item::Decl(d) => Some(d.kind.node.clone()),
        Item::Use(_) => None,
    });
    match (&decl, index.as_deref()) {
        (Some(DeclKind::Pose { value, .. }), Some(ix)) | (Some(DeclKind::Home { value, .. }), Some(ix)) => {
            match eval_pose(ws, file, ix, &value.node, target, 0) {
                Some(p) => {
                    let _ = write!(s, "\nin `base`: {}", fmt_m(p));
                    if let Some(o) = &value.node.orientation {
                        let _ = write!(s, ", {}", orientation_text(&text, o.span));
                    }
                    s.push('\n');
                }
                None => {
                    let _ = write!(s, "\n{}\n", relative_to(&value.node.position.node));
                }
            }
        }
        (Some(DeclKind::Tune { body, .. }), _) => {
            let _ = write!(s, "\n{}\n", tune_text(&text, &body.node));
        }
        (Some(DeclKind::Routine { body, .. }), _) => {
            let n = body.node.stmts.len();
            let _ = write!(s, "\n{n} statement{}\n", if n == 1 { "" } else { "s" });
        }
        _ => {}
    }
    let line = LineIndex::new(&text).position(&text, def.name_span.start).line + 1;
    let name = file.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let _ = write!(s, "\n*{} `{}`, {name}:{line}*", def.kind.keyword(), def.name);
    s
}

fn orientation_text(text: &str, span: Span) -> String {
    text.get(span.start..span.end).unwrap_or("").to_string()
}

fn relative_to(p: &ast::Position) -> String {
    match &p.base.node {
        ast::PosBase::Gripper(a) => {
            format!("relative to the {} gripper's designed position where it is used", a.as_str())
        }
        ast::PosBase::Home => "relative to the moving arm's home pose".to_string(),
        ast::PosBase::Table(_) => "relative to the table (the library's `workcell.ron`)".to_string(),
        _ => "evaluated where it is used".to_string(),
    }
}

fn tune_text(text: &str, body: &ast::TuneBody) -> String {
    let clause =
        |k: &str| body.clauses.iter().find(|c| c.node.keyword() == k).and_then(|c| text.get(c.span.start..c.span.end));
    let mut parts = Vec::new();
    if let Some(b) = &body.base {
        parts.push(format!("starts from tune `{}`", b.node));
    }
    let pick = clause("pick").map(|p| p.trim_start_matches("pick").trim().to_string());
    parts.push(format!(
        "fine-tune: takes the {} point of the garment's point cloud",
        pick.as_deref().unwrap_or("nearest")
    ));
    if let Some(r) = clause("search") {
        parts.push(format!("candidates within `{}` of the designed point", r.trim_start_matches("search").trim()));
    }
    match clause("max") {
        Some(m) => {
            parts.push(format!("the compiler verifies corrections up to `{}`", m.trim_start_matches("max").trim()))
        }
        None => parts.push("the compiler verifies corrections over the whole search region".to_string()),
    }
    if let Some(o) = clause("offset") {
        parts.push(format!("then adds `{}`", o.trim_start_matches("offset").trim()));
    }
    parts.join("; ")
}

/// Metres of a scalar written with a length unit (or `0`), `None` for names and other units.
fn metres(s: &ast::Scalar) -> Option<f64> {
    let ast::Scalar::Quantity(q) = s else { return None };
    let n: f64 = q.number.node.parse().ok()?;
    match &q.unit {
        None if n == 0.0 => Some(0.0),
        None => None,
        Some(u) => match drape_compiler::units::unit(&u.node)? {
            (drape_compiler::units::Kind::Length, c) => Some(c.to_si(n)),
            _ => None,
        },
    }
}

fn tuple_m(t: &ast::Tuple) -> Option<[f64; 3]> {
    if t.items.len() != 3 {
        return None;
    }
    Some([metres(&t.items[0].node)?, metres(&t.items[1].node)?, metres(&t.items[2].node)?])
}

/// The position of a pose in `base`, metres, where it does not depend on where it is used
/// (literals, named poses, `in table`, offsets by literals and vector consts).
fn eval_pose(
    ws: &Workspace,
    file: &Path,
    ix: &FileIndex,
    p: &ast::PoseExpr,
    target: Option<&Target>,
    depth: usize,
) -> Option<[f64; 3]> {
    if depth > 16 {
        return None;
    }
    let pos = &p.position.node;
    let mut at = match &pos.base.node {
        ast::PosBase::Literal { tuple, frame } => {
            let v = tuple_m(&tuple.node)?;
            match frame.as_ref().map(|f| f.node) {
                Some(ast::FrameName::Table) => {
                    let c = target?.workcell.table.top_center;
                    [c[0] + v[0], c[1] + v[1], c[2] + v[2]]
                }
                _ => v,
            }
        }
        ast::PosBase::Named(n) => {
            let (f, def) = ws.resolve(file, ix, &n.node)?;
            let fix = ws.index(&f)?;
            let Item::Decl(d) = &fix.ast.as_ref()?.items.get(def.item)?.node else { return None };
            let DeclKind::Pose { value, .. } = &d.kind.node else { return None };
            eval_pose(ws, &f, &fix, &value.node, target, depth + 1)?
        }
        _ => return None,
    };
    for o in &pos.offsets {
        let v = match &o.vector.node {
            ast::VectorExpr::Tuple(t) => tuple_m(t)?,
            ast::VectorExpr::Name { negated, name } => {
                let (f, def) = ws.resolve(file, ix, &name.node)?;
                let fix = ws.index(&f)?;
                let Item::Decl(d) = &fix.ast.as_ref()?.items.get(def.item)?.node else { return None };
                let DeclKind::Const { value, .. } = &d.kind.node else { return None };
                let ast::ConstExpr::Tuple(t) = &value.node else { return None };
                let v = tuple_m(t)?;
                if *negated { [-v[0], -v[1], -v[2]] } else { v }
            }
        };
        let sign = if o.negative { -1.0 } else { 1.0 };
        for k in 0..3 {
            at[k] += sign * v[k];
        }
    }
    Some(at)
}

fn fmt_m(p: [f64; 3]) -> String {
    format!("({:.3}, {:.3}, {:.3}) m", p[0], p[1], p[2])
}

fn arm_pose_text(p: &ArmPose) -> String {
    let o = match p.orientation {
        IrOrientation::Free => String::new(),
        IrOrientation::Axis { axis } => {
            let words = [
                drape_grammar::ast::DirWord::Up,
                drape_grammar::ast::DirWord::Down,
                drape_grammar::ast::DirWord::Forward,
                drape_grammar::ast::DirWord::Back,
                drape_grammar::ast::DirWord::Left,
                drape_grammar::ast::DirWord::Right,
            ];
            match words.iter().find(|w| (0..3).all(|k| (w.vector()[k] - axis[k]).abs() < 1e-9)) {
                Some(w) => format!(", pointing {}", w.as_str()),
                None => format!(", pointing ({:.2}, {:.2}, {:.2})", axis[0], axis[1], axis[2]),
            }
        }
        IrOrientation::Fixed { quaternion: q } => {
            format!(", quat ({:.3}, {:.3}, {:.3}, {:.3})", q[0], q[1], q[2], q[3])
        }
    };
    format!("{}{o}", fmt_m(p.position))
}

/// The designed poses after the statement at `span`, and, after a kinematic check, the joints at
/// its last waypoint with the margin to the nearest joint limit.
fn step_hover(path: &Path, doc: &Document, analysis: &Analysis, target: Option<&Target>, span: Span) -> Option<String> {
    let mut s = String::new();
    let (mut described, mut more) = (0, 0);
    for strategy in &analysis.strategies {
        let matches = |r: &drape_compiler::ir::SourceRef| r.span == span && Some(r.file) == analysis.file;
        // The statement's own steps, or those of the routine a `do` here runs.
        let own = strategy
            .steps
            .iter()
            .filter(|st| matches(&st.source) || st.called_from.iter().any(matches))
            .collect::<Vec<_>>();
        let starts = matches(&strategy.start.source);
        if own.is_empty() && !starts {
            continue;
        }
        if described == MAX_STRATEGIES {
            more += 1;
            continue;
        }
        described += 1;
        if let Some(last) = own.last() {
            let steps = if own.len() == 1 { "" } else { "s" };
            let _ = writeln!(s, "**{}**: {} step{steps}; after it:\n", strategy.id, own.len());
            for (arm, st) in [("left", &last.after.left), ("right", &last.after.right)] {
                let holding = if st.holding { ", holding" } else { "" };
                let _ = writeln!(s, "- {arm}: {}{holding}", arm_pose_text(&st.pose));
            }
        } else {
            let _ = writeln!(s, "**{}** starts with:\n", strategy.id);
            let _ = writeln!(s, "- left: {}", arm_pose_text(&strategy.start.poses.left));
            let _ = writeln!(s, "- right: {}", arm_pose_text(&strategy.start.poses.right));
        }
        s.push('\n');
    }
    if more > 0 {
        let _ = writeln!(s, "and {more} more strateg{} that run it\n", if more == 1 { "y" } else { "ies" });
    }
    let start = doc.lines.position(&doc.text, span.start);
    let mut plans_described = 0;
    for plan in &analysis.plans {
        let steps: Vec<&plan::Step> = plan
            .steps
            .iter()
            .filter(|st| {
                let here = |sp: &plan::SourceSpan| {
                    crate::text::canon(&sp.file) == path
                        && sp.line == start.line + 1
                        && sp.column == column_chars(doc, span.start)
                };
                let mut at = Some(&st.span);
                while let Some(sp) = at {
                    if here(sp) {
                        return true;
                    }
                    at = sp.called_from.as_deref();
                }
                false
            })
            .collect();
        let Some(last) = steps.last() else { continue };
        if plans_described == MAX_STRATEGIES {
            break;
        }
        plans_described += 1;
        // Each arm's joints at the end of the statement: its last waypoint up to there.
        let mut joints: [Option<drape_robot::Joints>; 2] =
            [Some(plan.start.joints.left), Some(plan.start.joints.right)];
        for a in plan.steps.iter().take_while(|st| st.index <= last.index).flat_map(|st| &st.actions) {
            if let plan::Action::Move(t) = a {
                for w in &t.points {
                    if let Some(l) = &w.left {
                        joints[0] = Some(l.joints);
                    }
                    if let Some(r) = &w.right {
                        joints[1] = Some(r.joints);
                    }
                }
            }
        }
        let _ = writeln!(
            s,
            "\n**plan** {}: {:.1} s to {:.1} s of {:.1} s; at the end of it:",
            plan.header.strategy,
            steps.first().map_or(last.start_time, |f| f.start_time),
            last.start_time + last.duration,
            plan.header.duration
        );
        for (k, arm) in [Arm::Left, Arm::Right].into_iter().enumerate() {
            let Some(q) = joints[k] else { continue };
            let qs: Vec<String> = q.iter().map(|x| format!("{:.2}", x)).collect();
            let _ = write!(s, "- {} joints ({}) rad", if k == 0 { "left" } else { "right" }, qs.join(", "));
            if let Some(t) = target {
                let chain = t.robot.arm(arm);
                let (margin, j) = (0..drape_robot::DOF)
                    .map(|i| ((q[i] - chain.lower()[i]).min(chain.upper()[i] - q[i]), i))
                    .fold((f64::INFINITY, 0), |m, x| if x.0 < m.0 { x } else { m });
                let name = chain.joint_names().get(j).cloned().unwrap_or_default();
                let _ = write!(s, "; nearest limit: {name}, {:.1} deg away", margin.to_degrees());
            }
            s.push('\n');
        }
    }
    (!s.is_empty()).then_some(s)
}

fn column_chars(doc: &Document, offset: usize) -> u32 {
    let p = doc.lines.position(&doc.text, offset);
    let line_start = doc.lines.offset(&doc.text, Position { line: p.line, character: 0 });
    doc.text.get(line_start..offset).map_or(0, |s| s.chars().count()) as u32 + 1
}

// -------------------------------------------------------------------------------------- completion

/// The units, by kind.
pub const UNITS: &[(&str, &str)] = &[
    ("cm", "length"),
    ("mm", "length"),
    ("m", "length"),
    ("deg", "angle"),
    ("rad", "angle"),
    ("s", "duration"),
    ("ms", "duration"),
    ("cm/s", "speed"),
    ("mm/s", "speed"),
    ("m/s", "speed"),
];

/// The direction words and axes.
pub const DIRECTIONS: &[&str] =
    &["down", "up", "left", "right", "forward", "back", "above", "below", "x", "-x", "y", "-y", "z", "-z"];

const STATEMENTS: &[&str] = &["start", "grasp", "release", "stretch", "slide", "move", "wait", "do"];
const DECLARATIONS: &[&str] = &["use", "pose", "const", "tune", "garment", "home", "routine", "strategy"];
const CLAUSES: &[&str] = &[
    "at",
    "pointing",
    "yaw",
    "rpy",
    "quat",
    "oriented",
    "approach",
    "from",
    "by",
    "retreat",
    "fine_tune",
    "pick",
    "search",
    "max",
    "offset",
    "holds",
    "to",
    "of",
    "span",
    "along",
    "over",
    "onto",
    "advance",
    "via",
    "in",
    "both",
    "table",
    "home",
];
const FEATURES: &[&str] = &["nearest", "lowest", "corner", "learned_corner", "extreme"];
const TABLE_POINTS: &[&str] = &["center", "near_edge", "far_edge", "left_edge", "right_edge"];

fn item(label: &str, kind: CompletionItemKind, detail: &str) -> CompletionItem {
    CompletionItem {
        label: label.to_string(),
        kind: Some(kind),
        detail: (!detail.is_empty()).then(|| detail.to_string()),
        ..Default::default()
    }
}

/// Names visible in the file: its own, then imported ones (with what each is).
fn names_in_scope(ws: &Workspace, path: &Path, index: &FileIndex) -> Vec<(String, DefKind, String)> {
    let mut out: Vec<(String, DefKind, String)> = index
        .defs
        .iter()
        .filter(|d| d.kind.is_named())
        .map(|d| (d.name.clone(), d.kind, first_doc_line(&d.docs)))
        .collect();
    for i in &index.imports {
        let module = ws.resolve_module(path, &i.relative_path());
        let mix = module.as_ref().and_then(|m| ws.index(m));
        for (name, _) in &i.names {
            if let Some(d) = mix.as_ref().and_then(|m| m.def(name)) {
                out.push((name.clone(), d.kind, first_doc_line(&d.docs)));
            }
        }
    }
    out
}

fn first_doc_line(docs: &str) -> String {
    docs.lines().next().unwrap_or("").to_string()
}

fn def_kind(kind: DefKind) -> CompletionItemKind {
    match kind {
        DefKind::Routine => CompletionItemKind::FUNCTION,
        DefKind::Const => CompletionItemKind::CONSTANT,
        DefKind::Tune => CompletionItemKind::PROPERTY,
        _ => CompletionItemKind::VARIABLE,
    }
}

/// Completions at `offset`: units after a number, directions after `pointing`/`from`/`along`/
/// `retreat`, routines after `do`, tunes after `fine_tune`, features after `pick`, table points
/// after `table.`, the exported names of a module inside `use m::{...}`, else names in scope and
/// keywords.
pub fn complete(ws: &Workspace, path: &Path, doc: &Document, offset: usize) -> Vec<CompletionItem> {
    let text = &doc.text;
    let mut offset = offset.min(text.len());
    while offset > 0 && !text.is_char_boundary(offset) {
        offset -= 1;
    }
    let line_start = text[..offset].rfind('\n').map_or(0, |i| i + 1);
    let line = &text[line_start..offset];
    // The word being typed, and what is before it.
    let typed_len = line.chars().rev().take_while(|c| c.is_ascii_alphanumeric() || *c == '_').count();
    let before = line[..line.len() - typed_len].trim_end();
    let previous_word = before.rsplit(|c: char| !(c.is_ascii_alphanumeric() || c == '_')).next().unwrap_or("");
    let scope = names_in_scope(ws, path, &doc.index);
    let names_of = |kind: DefKind| -> Vec<CompletionItem> {
        scope.iter().filter(|(_, k, _)| *k == kind).map(|(n, k, d)| item(n, def_kind(*k), d)).collect()
    };
    // Inside `use m::{...}`: what the module defines.
    if let Some(after_use) = line.trim_start().strip_prefix("use ")
        && let Some(open) = after_use.find("::{")
        && !after_use[open..].contains('}')
    {
        let segments: Vec<&str> = after_use[..open].split("::").map(str::trim).collect();
        let mut rel = PathBuf::new();
        for (i, s) in segments.iter().enumerate() {
            if i + 1 == segments.len() { rel.push(format!("{s}.drape")) } else { rel.push(s) }
        }
        let Some(module) = ws.resolve_module(path, &rel) else { return Vec::new() };
        let Some(mix) = ws.index(&module) else { return Vec::new() };
        return mix
            .defs
            .iter()
            .filter(|d| d.kind.is_named())
            .map(|d| item(&d.name, def_kind(d.kind), &first_doc_line(&d.docs)))
            .collect();
    }
    // A number just typed (`8`, `8 `): its unit.
    let number_before = |s: &str| s.chars().last().is_some_and(|c| c.is_ascii_digit() || c == '.');
    let typed = &line[line.len() - typed_len..];
    if (typed_len == 0 && number_before(line.trim_end()) && line.ends_with(' '))
        || (typed_len == 0 && number_before(line))
        || (typed_len > 0
            && typed.chars().next().is_some_and(|c| c.is_ascii_alphabetic())
            && number_before(before)
            && !before.ends_with('('))
        || (typed_len > 0 && typed.starts_with(|c: char| c.is_ascii_digit()))
    {
        return UNITS.iter().map(|(u, k)| item(u, CompletionItemKind::UNIT, k)).collect();
    }
    if before.ends_with("table.") || line.ends_with("table.") {
        return TABLE_POINTS.iter().map(|p| item(p, CompletionItemKind::FIELD, "a point of the table top")).collect();
    }
    match previous_word {
        "do" => return names_of(DefKind::Routine),
        "pointing" | "from" | "along" | "retreat" | "extreme" => {
            let mut v: Vec<_> =
                DIRECTIONS.iter().map(|d| item(d, CompletionItemKind::ENUM_MEMBER, "direction")).collect();
            v.extend(names_of(DefKind::Const));
            return v;
        }
        "fine_tune" => {
            let mut v = names_of(DefKind::Tune);
            v.extend(["pick", "search", "max", "offset"].iter().map(|k| item(k, CompletionItemKind::KEYWORD, "")));
            return v;
        }
        "pick" => return FEATURES.iter().map(|f| item(f, CompletionItemKind::ENUM_MEMBER, "feature")).collect(),
        "oriented" => return names_of(DefKind::Const),
        "grasp" | "release" | "move" | "start" => {
            let mut v: Vec<_> =
                ["left", "right"].iter().map(|a| item(a, CompletionItemKind::ENUM_MEMBER, "arm")).collect();
            if previous_word != "grasp" && previous_word != "start" {
                v.push(item("both", CompletionItemKind::ENUM_MEMBER, "both arms"));
            }
            return v;
        }
        _ => {}
    }
    let mut v: Vec<CompletionItem> = scope.iter().map(|(n, k, d)| item(n, def_kind(*k), d)).collect();
    let at_line_start = before.is_empty();
    let inside_block = text[..offset].matches('{').count() > text[..offset].matches('}').count();
    let keywords: Vec<&str> = match (at_line_start, inside_block) {
        (true, true) => STATEMENTS.to_vec(),
        (true, false) => DECLARATIONS.to_vec(),
        _ => CLAUSES.iter().chain(["left", "right"].iter()).copied().collect(),
    };
    v.extend(keywords.into_iter().map(|k| item(k, CompletionItemKind::KEYWORD, "")));
    v
}
