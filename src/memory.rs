//! Fallible allocation of the buffers whose size a caller chooses (`n_systems`, `num_envs`):
//! a size that cannot be allocated is an error naming the argument (`MemoryError` in
//! Python, as numpy raises for an array that does not fit), never an abort of the process.

use crate::error::ParamError;

/// An empty vector with room for exactly `n` elements, or an error naming `name` (whose
/// value is `n`) when the allocator refuses.
pub fn try_with_capacity<T>(name: &'static str, n: usize) -> Result<Vec<T>, ParamError> {
    let mut v = Vec::new();
    match v.try_reserve_exact(n) {
        Ok(()) => Ok(v),
        Err(_) => Err(out_of_memory(name, n, n.checked_mul(size_of::<T>()))),
    }
}

/// An empty vector with room for `len` elements, for a buffer that `name = n` sizes, or an
/// error naming `name` when the allocator refuses.
pub fn try_buffer<T>(name: &'static str, n: usize, len: usize) -> Result<Vec<T>, ParamError> {
    let mut v = Vec::new();
    match v.try_reserve_exact(len) {
        Ok(()) => Ok(v),
        Err(_) => Err(out_of_memory(name, n, len.checked_mul(size_of::<T>()))),
    }
}

/// `n` copies of `value`, or an error naming `name` when they cannot be allocated.
pub fn try_filled<T: Clone>(name: &'static str, n: usize, value: T) -> Result<Vec<T>, ParamError> {
    let mut v = try_with_capacity(name, n)?;
    v.resize(n, value);
    Ok(v)
}

/// The items of `items` (whose length it knows) in a new vector, or an error naming `name`
/// (whose value is `n`) when they cannot be allocated.
pub fn try_collect<T>(
    name: &'static str,
    n: usize,
    items: impl ExactSizeIterator<Item = T>,
) -> Result<Vec<T>, ParamError> {
    let len = items.len();
    let mut v = Vec::new();
    v.try_reserve_exact(len)
        .map_err(|_| out_of_memory(name, n, len.checked_mul(size_of::<T>())))?;
    v.extend(items);
    Ok(v)
}

/// The error for `name = n` whose buffers (one of them `bytes` long) do not fit.
pub fn out_of_memory(name: &'static str, n: usize, bytes: Option<usize>) -> ParamError {
    let size = match bytes {
        Some(b) => format!("{:.3} GiB", b as f64 / (1u64 << 30) as f64),
        None => "more than the address space".to_string(),
    };
    ParamError::out_of_memory(
        name,
        format!("{name} = {n} needs more memory than can be allocated (one buffer: {size})"),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_that_cannot_fit_are_errors_not_aborts() {
        // Beyond isize::MAX bytes (capacity overflow) and beyond the address space (8 PiB):
        // neither touches memory.
        for n in [usize::MAX, usize::MAX / 8, 1 << 50] {
            let e = try_with_capacity::<f64>("num_envs", n).unwrap_err();
            assert!(e.out_of_memory && e.name == "num_envs", "{e:?}");
            assert!(
                e.message
                    .starts_with(&format!("num_envs = {n} needs more memory"))
            );
        }
        assert!(try_filled::<u8>("n_systems", usize::MAX, 0).is_err());
    }

    #[test]
    fn sizes_that_fit_are_filled() {
        assert_eq!(try_filled("n", 3, 1.5).unwrap(), vec![1.5; 3]);
        assert_eq!(try_with_capacity::<u8>("n", 0).unwrap().capacity(), 0);
    }
}
