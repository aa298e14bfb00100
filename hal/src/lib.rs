//! moca-hal: device traits and their sim and real backends; built by issue 5.
