//! Accuracy metrics of the 2D coupled scenes (issue 5), from recordings.
