//! moca-tasks: the algorithms as pure tasks (control, planning, vision, follow-me,
//! localization). A task is a struct built once from its parameters with a `step` from an
//! input struct to an output struct: no I/O, no clock, no lock, no allocation after
//! construction (DESIGN.md section 2).
#![warn(missing_docs)]

pub mod control;
pub mod followme;
pub mod localization;
pub mod planning;
pub mod vision;
