//! atomistic
