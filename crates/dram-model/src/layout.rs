//! Named views into the one flat parameter buffer (and its gradient twin).
//!
//! Every parameter tensor of a model has a PyTorch `state_dict` name, a shape
//! and an offset; tensors are contiguous and in construction order, so the
//! buffer is a plain `Vec<f32>` and the gradient buffer has the same layout.

/// One named tensor in the flat buffer.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TensorSpec {
    /// The PyTorch `state_dict` name, e.g. `monadic.blocks.0.conv1.weight`.
    pub name: String,
    /// Its shape, e.g. `[64, 73, 3]`.
    pub shape: Vec<usize>,
    /// Offset of its first element in the flat buffer.
    pub offset: usize,
}

impl TensorSpec {
    /// Number of elements.
    pub fn len(&self) -> usize {
        self.shape.iter().product()
    }

    /// Whether it has no elements.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The element range in the flat buffer.
    pub fn range(&self) -> std::ops::Range<usize> {
        self.offset..self.offset + self.len()
    }
}

/// The layout of a flat parameter buffer.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ParamLayout {
    tensors: Vec<TensorSpec>,
    len: usize,
}

impl ParamLayout {
    /// An empty layout.
    pub fn new() -> ParamLayout {
        ParamLayout::default()
    }

    /// Appends a tensor and returns its offset.
    pub fn push(&mut self, name: String, shape: Vec<usize>) -> usize {
        let offset = self.len;
        let t = TensorSpec { name, shape, offset };
        self.len += t.len();
        self.tensors.push(t);
        offset
    }

    /// Total elements.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether the layout holds no elements.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// All tensors, in buffer order.
    pub fn tensors(&self) -> &[TensorSpec] {
        &self.tensors
    }

    /// The tensor named `name`.
    pub fn get(&self, name: &str) -> Option<&TensorSpec> {
        self.tensors.iter().find(|t| t.name == name)
    }

    /// The slice of `flat` holding tensor `name`.
    pub fn view<'a>(&self, flat: &'a [f32], name: &str) -> Option<&'a [f32]> {
        self.get(name).and_then(|t| flat.get(t.range()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tensors_are_contiguous_in_push_order() {
        let mut l = ParamLayout::new();
        assert_eq!(l.push("a.weight".into(), vec![2, 3]), 0);
        assert_eq!(l.push("a.bias".into(), vec![2]), 6);
        assert_eq!(l.len(), 8);
        let flat: Vec<f32> = (0..8).map(|v| v as f32).collect();
        assert_eq!(l.view(&flat, "a.bias"), Some(&[6.0, 7.0][..]));
        assert_eq!(l.view(&flat, "nope"), None);
    }
}
