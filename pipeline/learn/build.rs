//! unbolt-learn's build script: libtorch's rpath (see ../build/torch_rpath.rs) and the
//! C++ shim over libtorch's CPU autocast (csrc/autocast.cpp), compiled against the same
//! libtorch headers that torch-sys builds its own wrapper with.

use std::path::PathBuf;

include!("../build/torch_rpath.rs");

fn main() {
    link_libtorch("rustc-link-arg=");
    println!("cargo:rerun-if-changed=csrc/autocast.cpp");
    println!("cargo:rerun-if-changed=../build/torch_rpath.rs");
    println!("cargo:rerun-if-env-changed=LIBTORCH_CXX11_ABI");
    // torch-sys publishes the lib directory it linked against; the headers sit beside it.
    let Ok(lib_dir) = std::env::var("DEP_TCH_LIBTORCH_LIB") else {
        panic!("torch-sys did not say which libtorch it linked (DEP_TCH_LIBTORCH_LIB)");
    };
    let root = PathBuf::from(lib_dir).join("..");
    let abi = std::env::var("LIBTORCH_CXX11_ABI").unwrap_or_else(|_| "1".to_owned());
    cc::Build::new()
        .cpp(true)
        .file("csrc/autocast.cpp")
        .include(root.join("include"))
        .include(root.join("include/torch/csrc/api/include"))
        .flag("-std=c++17")
        .flag(format!("-D_GLIBCXX_USE_CXX11_ABI={abi}"))
        .flag("-DGLOG_USE_GLOG_EXPORT")
        .warnings(false)
        .compile("unbolt_autocast");
}
