//! Ghost coarse field: the particle displacement at ghost and boundary atom sites over the MD sub-steps.
