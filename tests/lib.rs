//! cross-process tests
