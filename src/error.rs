//! The one error type of the core: an argument outside its accepted range, or a size that
//! cannot be allocated. The bindings turn it into `ValueError` or `MemoryError`.

use std::fmt;

/// An argument outside its accepted range. The message names the argument and the range.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamError {
    pub name: &'static str,
    pub message: String,
    /// Whether the argument is valid but the memory it asks for cannot be allocated
    /// (`MemoryError` in Python) rather than outside its range (`ValueError`).
    pub out_of_memory: bool,
}

impl ParamError {
    pub fn new(name: &'static str, message: impl Into<String>) -> Self {
        Self {
            name,
            message: message.into(),
            out_of_memory: false,
        }
    }

    /// `name`'s value asks for more memory than can be allocated.
    pub fn out_of_memory(name: &'static str, message: impl Into<String>) -> Self {
        Self {
            out_of_memory: true,
            ..Self::new(name, message)
        }
    }
}

impl fmt::Display for ParamError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.message)
    }
}

impl std::error::Error for ParamError {}
