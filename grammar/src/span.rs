//! Source spans and spanned nodes.

use std::fmt;

use serde::{Deserialize, Serialize};

/// A byte range `start..end` in one source file's text.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Default, Serialize, Deserialize)]
pub struct Span {
    /// First byte.
    pub start: usize,
    /// One past the last byte.
    pub end: usize,
}

impl Span {
    /// `start..end`; swaps the bounds if they are reversed.
    pub fn new(start: usize, end: usize) -> Span {
        if start <= end { Span { start, end } } else { Span { start: end, end: start } }
    }

    /// An empty span at `at`.
    pub fn point(at: usize) -> Span {
        Span { start: at, end: at }
    }

    /// Length in bytes.
    pub fn len(&self) -> usize {
        self.end - self.start
    }

    /// Whether the span covers no byte.
    pub fn is_empty(&self) -> bool {
        self.start == self.end
    }

    /// The smallest span covering both.
    pub fn join(self, other: Span) -> Span {
        Span { start: self.start.min(other.start), end: self.end.max(other.end) }
    }

    /// Whether `offset` lies in `start..end`.
    pub fn contains(&self, offset: usize) -> bool {
        (self.start..self.end).contains(&offset)
    }
}

impl From<Span> for miette::SourceSpan {
    fn from(s: Span) -> miette::SourceSpan {
        miette::SourceSpan::new(s.start.into(), s.len())
    }
}

impl fmt::Display for Span {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}..{}", self.start, self.end)
    }
}

/// A syntax-tree node and the source it came from.
///
/// Equality ignores the span, so that two trees parsed from differently laid out text compare
/// equal when they say the same thing (the formatter's law `parse(fmt(x)) == parse(x)`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Node<T> {
    /// The node.
    pub node: T,
    /// Where it is in its file.
    pub span: Span,
}

impl<T> Node<T> {
    /// Wraps `node` with `span`.
    pub fn new(node: T, span: Span) -> Node<T> {
        Node { node, span }
    }

    /// Maps the node, keeping the span.
    pub fn map<U>(self, f: impl FnOnce(T) -> U) -> Node<U> {
        Node { node: f(self.node), span: self.span }
    }

    /// Borrows the node with the same span.
    pub fn as_ref(&self) -> Node<&T> {
        Node { node: &self.node, span: self.span }
    }
}

impl<T: PartialEq> PartialEq for Node<T> {
    fn eq(&self, other: &Self) -> bool {
        self.node == other.node
    }
}

impl<T: Eq> Eq for Node<T> {}

impl<T> std::ops::Deref for Node<T> {
    type Target = T;
    fn deref(&self) -> &T {
        &self.node
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn node_equality_ignores_spans() {
        assert_eq!(Node::new(1, Span::new(0, 1)), Node::new(1, Span::new(5, 9)));
        assert_ne!(Node::new(1, Span::new(0, 1)), Node::new(2, Span::new(0, 1)));
    }

    #[test]
    fn span_ops() {
        let s = Span::new(9, 3);
        assert_eq!((s.start, s.end, s.len()), (3, 9, 6));
        assert_eq!(s.join(Span::new(10, 12)), Span::new(3, 12));
        assert!(Span::point(4).is_empty() && s.contains(3) && !s.contains(9));
    }
}
