//! Spanned syntax-tree nodes; the [`Span`] type itself lives with the diagnostics that point
//! with it.

use serde::{Deserialize, Serialize};

pub use drape_diagnostics::Span;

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
