//! A plant in another process fails as an error at the library's entry points.
//!
//! [`Plant::step`](crate::sim::plant::Plant::step) and the other per-step methods cannot return
//! an error (an in-process plant cannot fail, and a `Result` per step would be paid by every
//! plant). A plant whose process died, hung past its deadline or answered nonsense
//! ([`GymPlant`](crate::sim::gym::GymPlant)) therefore unwinds with a [`PlantFailure`] payload
//! through [`fail`], which does not run the panic hook (nothing is printed), and the entry points
//! that step plants (`run::start`/`resume`/`run_to_end`, their RPO/PPO twins, `polish::polish`)
//! catch it with [`catch_plant_failure`] and return it as an error value. Nothing global is
//! installed: no panic hook, no state.

use crate::sim::plant::PlantFailure;
use std::panic::{AssertUnwindSafe, catch_unwind, resume_unwind};

impl std::error::Error for PlantFailure {}

/// Ends the plant call in flight with `why` (caught by [`catch_plant_failure`]).
pub fn fail(why: String) -> ! {
    resume_unwind(Box::new(PlantFailure(why)))
}

/// Runs `f`; a [`PlantFailure`] unwinding out of it is returned as `Err`, any other panic goes
/// on unwinding. What `f` was building is dropped (the run directory keeps its last checkpoint).
pub fn catch_plant_failure<T>(f: impl FnOnce() -> T) -> Result<T, PlantFailure> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(v) => Ok(v),
        Err(payload) => match payload.downcast::<PlantFailure>() {
            Ok(failure) => Err(*failure),
            Err(other) => resume_unwind(other),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_plant_failure_is_an_error_and_other_panics_unwind_on() {
        assert_eq!(catch_plant_failure(|| 3), Ok(3));
        let err = catch_plant_failure(|| -> u8 { fail("the bridge died".into()) }).unwrap_err();
        assert_eq!(err.to_string(), "the bridge died");
        let other = catch_unwind(|| catch_plant_failure(|| resume_unwind(Box::new(7u8))));
        assert_eq!(*other.unwrap_err().downcast::<u8>().unwrap(), 7);
    }
}
