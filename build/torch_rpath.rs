//! Build script shared by the crates whose binaries link libtorch: records libtorch's folder as
//! an rpath so the binaries run without LD_LIBRARY_PATH. torch-sys (`links = "tch"`) tells us
//! the folder as DEP_TCH_LIBTORCH_LIB.
pub fn main() {
    println!("cargo:rerun-if-env-changed=DEP_TCH_LIBTORCH_LIB");
    if let Ok(dir) = std::env::var("DEP_TCH_LIBTORCH_LIB") {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{dir}");
    }
}
