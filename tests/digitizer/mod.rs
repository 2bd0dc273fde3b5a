//! End-to-end tests of the digitizer: real ptys between serialport and the emulator, the CLI
//! run functions, replays of every committed session, and property tests of the parsers.
mod cli;
mod props;
mod pty;
mod sessions;
