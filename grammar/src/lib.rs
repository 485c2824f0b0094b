#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

pub mod ast;
pub mod comments;
pub use drape_diagnostics as diagnostics;
mod fmt;
mod parser;
mod span;

pub use fmt::{MAX_WIDTH, format, format_file, pose_expr as format_pose};
pub use parser::{KEYWORDS, SyntaxError, parse};
pub use span::{Node, Span};
