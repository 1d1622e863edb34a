//! Clarabel's SDP support calls BLAS and LAPACK through FFI declarations; with its `blas-src` and
//! `lapack-src` features on but no provider selected, the provider is ours to link. dsas links the
//! system OpenBLAS (Debian's `libopenblas-dev`, which `make deps` installs): it provides both, and
//! nothing is downloaded or compiled from source at build time.
fn main() {
    println!("cargo:rustc-link-lib=dylib=openblas");
    println!("cargo:rerun-if-changed=build.rs");
}
