//! Generates the `dsas.v1` messages, the tonic client and server, and the encoded file descriptor set
//! served by gRPC reflection. protoc comes from `protoc-bin-vendored`: nothing is installed or downloaded.
use std::path::PathBuf;

const PROTOS: &[&str] = &[
    "dsas/v1/problem.proto",
    "dsas/v1/gain_set.proto",
    "dsas/v1/shared_control.proto",
];

/// `dsas.bench.v1.StepEcho`, the floor of `dsas bench step`.
const BENCH_PROTO: &str = "dsas/bench/v1/echo.proto";

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out_dir = PathBuf::from(std::env::var("OUT_DIR")?);
    let protoc = protoc_bin_vendored::protoc_bin_path()?;
    let wkt_include = protoc_bin_vendored::include_path()?;

    let mut config = tonic_prost_build::Config::new();
    config.protoc_executable(&protoc);

    tonic_prost_build::configure()
        .build_client(true)
        .build_server(true)
        // prost's codec, with StepBatch's answer buffers handed back after encoding (src/codec.rs).
        .codec_path("crate::codec::RecyclingCodec")
        .file_descriptor_set_path(out_dir.join("dsas_v1_descriptor.bin"))
        .compile_with_config(
            config,
            PROTOS,
            &[".", wkt_include.to_str().ok_or("include path")?],
        )?;

    // The benchmark's echo service: reuses the dsas.v1 messages (extern path), generated into its own
    // directory so that it neither rewrites `dsas.v1.rs` nor enters the reflection descriptor set.
    let bench_out = out_dir.join("bench");
    std::fs::create_dir_all(&bench_out)?;
    let mut bench_config = tonic_prost_build::Config::new();
    bench_config.protoc_executable(&protoc);
    tonic_prost_build::configure()
        .build_client(true)
        .build_server(true)
        .out_dir(&bench_out)
        .extern_path(".dsas.v1", "crate::v1")
        .compile_with_config(
            bench_config,
            &[BENCH_PROTO],
            &[".", wkt_include.to_str().ok_or("include path")?],
        )?;

    for p in PROTOS.iter().chain([&BENCH_PROTO]) {
        println!("cargo:rerun-if-changed={p}");
    }
    println!("cargo:rerun-if-changed=build.rs");
    Ok(())
}
