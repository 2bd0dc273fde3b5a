//! Writing models for other tools: glTF with every layer and the walk ([`gltf`]), OBJ
//! ([`obj`]) and CSV tables of markers and joint centres ([`table`]).

pub mod gltf;
pub mod obj;
pub mod table;
