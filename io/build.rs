//! Compiles `proto/skyloop.proto` with protox (a protobuf compiler in Rust, so
//! the build needs no `protoc`): prost's message types for the recorder, and
//! the file descriptor set that each protobuf channel of `run.mcap` carries as
//! its schema, so readers decode the file without skyloop.

use prost::Message;

fn main() {
    println!("cargo:rerun-if-changed=proto/skyloop.proto");
    let fds =
        protox::compile(["proto/skyloop.proto"], ["proto"]).expect("proto/skyloop.proto compiles");
    let out = std::path::PathBuf::from(std::env::var("OUT_DIR").expect("cargo sets OUT_DIR"));
    std::fs::write(out.join("skyloop.fds.bin"), fds.encode_to_vec())
        .expect("OUT_DIR takes the descriptor set");
    // Serialize too, so a reader can turn a decoded message into the JSON twin.
    prost_build::Config::new()
        .type_attribute(".", "#[derive(serde::Serialize)]")
        .compile_fds(fds)
        .expect("prost generates the message types");
}
