//! Projection of atomic displacements onto particle coefficients.
