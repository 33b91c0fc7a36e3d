//! Parameters that passed their check. [`Check::checked`] is the only way to make a
//! [`Checked`], so a library entry point that takes `&Checked<P>` (the simulator's
//! start, the planner, the episode executor) knows its parameters are valid and never
//! checks them again; a stage checks once, before anything runs.

/// A parameter table with a check whose failure is the crate's own error.
pub trait Check: Sized {
    /// Why a value is refused (naming its key).
    type Error;

    /// Fails naming the first key whose value makes no sense.
    fn check(&self) -> Result<(), Self::Error>;

    /// The value, checked.
    fn checked(self) -> Result<Checked<Self>, Self::Error> {
        self.check()?;
        Ok(Checked(self))
    }
}

/// A value that passed [`Check::check`]; it reads as the value itself.
#[derive(Debug, Clone, PartialEq)]
pub struct Checked<P>(P);

impl<P> Checked<P> {
    /// The value, for changing it (it must be checked again to be used).
    pub fn into_inner(self) -> P {
        self.0
    }
}

impl<P> std::ops::Deref for Checked<P> {
    type Target = P;

    fn deref(&self) -> &P {
        &self.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, Clone, PartialEq)]
    struct Positive(i32);

    impl Check for Positive {
        type Error = String;
        fn check(&self) -> Result<(), String> {
            if self.0 > 0 {
                Ok(())
            } else {
                Err(format!("{} is not positive", self.0))
            }
        }
    }

    #[test]
    fn only_a_value_that_passes_its_check_is_checked() {
        assert_eq!(*Positive(3).checked().unwrap(), Positive(3));
        assert_eq!(Positive(-1).checked().unwrap_err(), "-1 is not positive");
        assert_eq!(Positive(2).checked().unwrap().into_inner(), Positive(2));
    }
}
