//! moca-tasks: the algorithms as pure tasks (control, planning, vision, follow-me); built by issues 4, 6, 7, 8.
