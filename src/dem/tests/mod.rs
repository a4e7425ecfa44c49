//! Physics tests of the engine (issue 3 and issue 8 lists).

mod cohesion;
mod lanes;
mod loading;
mod machine_code;
mod packings;
mod pair_contacts;
mod support;
mod walls;
mod yade_peer;
