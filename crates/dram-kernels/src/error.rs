//! The shape error shared by the kernel and layer crates.
//!
//! Public functions validate their slices against a small dims struct once, up
//! front, and report the first problem as a [`ShapeError`] naming the
//! operation, the argument and what was expected.

use core::fmt;

/// A slice or dimension that does not fit the operation it was given to.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ShapeError {
    /// A buffer has the wrong number of elements.
    Len {
        /// The operation, e.g. `"gemv"` or `"conv1d_forward"`.
        op: &'static str,
        /// The argument, e.g. `"x"` or `"dweight"`.
        arg: &'static str,
        /// The number of elements the dims call for.
        expected: usize,
        /// The number of elements given.
        got: usize,
    },
    /// A dimension or parameter is out of its valid range.
    Dim {
        /// The operation.
        op: &'static str,
        /// The dimension or parameter, e.g. `"kernel"`.
        arg: &'static str,
        /// The value given.
        value: usize,
        /// What it must satisfy, e.g. `">= 1"`.
        requirement: &'static str,
    },
    /// Two arguments disagree, e.g. the inner dimensions of a product.
    Mismatch {
        /// The operation.
        op: &'static str,
        /// What disagrees, e.g. `"a.cols != b.rows"`.
        what: &'static str,
        /// The left-hand value.
        left: usize,
        /// The right-hand value.
        right: usize,
    },
    /// A product of dimensions overflows `usize`.
    Overflow {
        /// The operation.
        op: &'static str,
        /// The argument whose size overflows.
        arg: &'static str,
    },
}

impl ShapeError {
    /// Checks `got == expected` for argument `arg` of `op`.
    #[inline]
    pub fn check_len(op: &'static str, arg: &'static str, expected: usize, got: usize) -> Result<(), ShapeError> {
        if expected == got { Ok(()) } else { Err(ShapeError::Len { op, arg, expected, got }) }
    }

    /// Multiplies dimensions, reporting overflow as an error on `arg` of `op`.
    #[inline]
    pub fn product(op: &'static str, arg: &'static str, dims: &[usize]) -> Result<usize, ShapeError> {
        dims.iter().try_fold(1usize, |acc, &d| acc.checked_mul(d)).ok_or(ShapeError::Overflow { op, arg })
    }
}

impl fmt::Display for ShapeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ShapeError::Len { op, arg, expected, got } => {
                write!(f, "{op}: argument `{arg}` has {got} elements, expected {expected}")
            }
            ShapeError::Dim { op, arg, value, requirement } => {
                write!(f, "{op}: `{arg}` = {value}, but it must be {requirement}")
            }
            ShapeError::Mismatch { op, what, left, right } => write!(f, "{op}: {what} ({left} vs {right})"),
            ShapeError::Overflow { op, arg } => {
                write!(f, "{op}: the size of `{arg}` overflows usize")
            }
        }
    }
}

impl std::error::Error for ShapeError {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_name_op_argument_and_sizes() {
        let e = ShapeError::check_len("gemv", "x", 12, 11).unwrap_err();
        assert_eq!(e.to_string(), "gemv: argument `x` has 11 elements, expected 12");
        assert!(ShapeError::check_len("gemv", "x", 3, 3).is_ok());
    }

    #[test]
    fn product_reports_overflow() {
        assert_eq!(ShapeError::product("op", "w", &[2, 3, 4]), Ok(24));
        assert_eq!(ShapeError::product("op", "w", &[usize::MAX, 2]), Err(ShapeError::Overflow { op: "op", arg: "w" }));
    }
}
