//! The build script of the library packages that link libtorch: an rpath to libtorch and
//! libtorch_cuda kept as a needed library (see build/torch_rpath.rs).

include!("build/torch_rpath.rs");

fn main() {
    link_libtorch("rustc-link-arg=");
}
