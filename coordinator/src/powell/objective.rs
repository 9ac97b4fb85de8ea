//! The objective seen by the search: one point at a time, infallible or fallible.

/// An objective function evaluated one point at a time.
///
/// The search calls [`evaluate`](Objective::evaluate) strictly sequentially and never
/// speculatively, in an order that depends only on `x0`, the options and the values
/// returned so far. Any value is accepted, including NaN and infinities, which are
/// handled exactly as SciPy handles them.
///
/// Implemented for every `FnMut(&[f64]) -> f64` closure.
pub trait Objective {
    /// The objective's value at `x` (`x.len()` is the problem's dimension).
    fn evaluate(&mut self, x: &[f64]) -> f64;
}

impl<F> Objective for F
where
    F: FnMut(&[f64]) -> f64,
{
    fn evaluate(&mut self, x: &[f64]) -> f64 {
        self(x)
    }
}

/// An objective whose evaluation can fail (a worker went away, a stored evaluation is
/// missing, the run was cancelled). The first error aborts the search, which returns it
/// in [`TryPowellError::Objective`](super::TryPowellError::Objective).
///
/// Implemented for every `FnMut(&[f64]) -> Result<f64, E>` closure.
pub trait TryObjective {
    /// The evaluation error.
    type Error;

    /// The objective's value at `x`, or why it could not be computed.
    fn try_evaluate(&mut self, x: &[f64]) -> Result<f64, Self::Error>;
}

impl<F, E> TryObjective for F
where
    F: FnMut(&[f64]) -> Result<f64, E>,
{
    type Error = E;

    fn try_evaluate(&mut self, x: &[f64]) -> Result<f64, E> {
        self(x)
    }
}

/// Adapter running an infallible [`Objective`] as a [`TryObjective`].
pub(crate) struct Infallible<'a, O: ?Sized>(pub(crate) &'a mut O);

impl<O: Objective + ?Sized> TryObjective for Infallible<'_, O> {
    type Error = std::convert::Infallible;

    fn try_evaluate(&mut self, x: &[f64]) -> Result<f64, Self::Error> {
        Ok(self.0.evaluate(x))
    }
}
