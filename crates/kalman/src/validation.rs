//! Helpers of the [`makrl_core::Validate`] impls of this crate's state types (each impl sits
//! beside its type, in the type's module).

use faer::Mat;
use makrl_core::{FieldPath, InvalidState};

/// Every entry of the matrix `field` is finite, and at most [`makrl_core::MAX_MAGNITUDE`] in
/// magnitude.
pub(crate) fn check_mat_finite(path: &FieldPath, field: &str, m: &Mat<f64>) -> Result<(), InvalidState> {
    for j in 0..m.ncols() {
        for i in 0..m.nrows() {
            let v = m[(i, j)];
            if !(v.is_finite() && v.abs() <= makrl_core::MAX_MAGNITUDE) {
                return Err(path.invalid(field, format!("entry ({i}, {j}) = {v} is not finite (or beyond ±1e100)")));
            }
        }
    }
    Ok(())
}
