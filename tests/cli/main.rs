//! End-to-end tests of the `drape` binary: one module per subcommand, one test binary (one link),
//! the helpers in [`support`].

mod support;

mod bad_input;
mod check;
mod compile;
mod explain;
mod fmt;
mod lsp;
mod perception;
mod plans;
mod robot;
#[cfg(feature = "ros")]
mod ros_sim;
mod run;
mod sim;
