// Included by the build scripts of the packages that link libtorch (`include!`).

/// Gives this package's binaries and tests an rpath to libtorch, so that they run
/// without LD_LIBRARY_PATH. torch-sys (a direct dependency for this reason alone)
/// publishes the lib directory it linked against as DEP_TCH_LIBTORCH_LIB.
///
/// It also keeps libtorch_cuda as a needed library when the libtorch has one: nothing
/// calls into it directly, so the linker's --as-needed would drop it, and then libtorch
/// never registers its CUDA backend and `tch::Cuda::is_available()` is false even on a
/// GPU machine.
fn link_libtorch(directive: &str) {
    println!("cargo:rerun-if-env-changed=DEP_TCH_LIBTORCH_LIB");
    if let Ok(lib_dir) = std::env::var("DEP_TCH_LIBTORCH_LIB") {
        println!("cargo:{directive}-Wl,-rpath,{lib_dir}");
        let cuda = std::path::Path::new(&lib_dir).join("libtorch_cuda.so");
        if cuda.exists() {
            println!(
                "cargo:{directive}-Wl,--no-as-needed,{},--as-needed",
                cuda.display()
            );
        }
    }
}
