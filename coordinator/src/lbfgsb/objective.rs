//! The objective seen by the search: value and gradient at one point at a time.

/// An objective returning its value and gradient at a point.
///
/// The search calls [`evaluate`](GradObjective::evaluate) strictly sequentially and never
/// speculatively, in an order that depends only on `x0`, the bounds, the options and the
/// values and gradients returned so far. Any value is accepted, NaN and infinities
/// included; they go through the same comparisons as in SciPy. The gradient must have
/// `x.len()` components.
///
/// Implemented for every `FnMut(&[f64]) -> (f64, Vec<f64>)` closure.
pub trait GradObjective {
    /// The objective's value and gradient at `x`.
    fn evaluate(&mut self, x: &[f64]) -> (f64, Vec<f64>);
}

impl<F: ?Sized> GradObjective for F
where
    F: FnMut(&[f64]) -> (f64, Vec<f64>),
{
    fn evaluate(&mut self, x: &[f64]) -> (f64, Vec<f64>) {
        self(x)
    }
}

/// An objective whose evaluation can fail (a worker went away, a stored evaluation is
/// missing, the run was cancelled). The first error aborts the search, which returns it
/// in [`TryLbfgsbError::Objective`](super::TryLbfgsbError::Objective).
///
/// Implemented for every `FnMut(&[f64]) -> Result<(f64, Vec<f64>), E>` closure.
pub trait TryGradObjective {
    /// The evaluation error.
    type Error;

    /// The objective's value and gradient at `x`, or why they could not be computed.
    fn try_evaluate(&mut self, x: &[f64]) -> Result<(f64, Vec<f64>), Self::Error>;
}

impl<F: ?Sized, E> TryGradObjective for F
where
    F: FnMut(&[f64]) -> Result<(f64, Vec<f64>), E>,
{
    type Error = E;

    fn try_evaluate(&mut self, x: &[f64]) -> Result<(f64, Vec<f64>), E> {
        self(x)
    }
}

/// Adapter running an infallible [`GradObjective`] as a [`TryGradObjective`].
pub(crate) struct Infallible<'a, O: ?Sized>(pub(crate) &'a mut O);

impl<O: GradObjective + ?Sized> TryGradObjective for Infallible<'_, O> {
    type Error = std::convert::Infallible;

    fn try_evaluate(&mut self, x: &[f64]) -> Result<(f64, Vec<f64>), Self::Error> {
        Ok(self.0.evaluate(x))
    }
}
