//! The one vector type of the fluid code, generic over the dimension D.
pub type Vector<const D: usize> = nalgebra::SVector<f64, D>;
