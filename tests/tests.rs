//! End-to-end tests of the `canter` binary and the committed artifacts. One binary for all
//! integration tests (faster to build); one module per area.

mod gltf_eval;
mod util;

mod animate;
mod bad_input;
mod blender;
mod browser;
mod canonical;
mod capture;
mod cli;
mod digitizer;
mod export;
mod gltf_validator;
mod input;
mod morph;
mod posture;
mod skin;
mod tape;
