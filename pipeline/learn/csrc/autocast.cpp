// libtorch's autocast with bfloat16, which tch 0.24 does not bind (it exposes CUDA's
// enabled flag only, with float16): the two calls of PyTorch's
// `torch.autocast(device, torch.bfloat16)` context manager, entering and leaving a region
// in which convolutions and matrix products run in bfloat16.
// Autocast state is thread-local in libtorch, as in PyTorch: a region covers the ops the
// calling thread dispatches. Errors are caught here: none may cross into Rust.

#include <ATen/autocast_mode.h>

extern "C" {

static at::DeviceType device_of(int cuda) { return cuda ? at::kCUDA : at::kCPU; }

// Enters a bfloat16 region on this thread for the CPU (cuda == 0) or CUDA. Writes
// whether autocast was enabled before, and its dtype, for the matching leave. Returns
// 0, or 1 when libtorch refused.
int unbolt_autocast_enter(int cuda, int* was_enabled, int* was_dtype) {
  try {
    const at::DeviceType device = device_of(cuda);
    *was_enabled = at::autocast::is_autocast_enabled(device) ? 1 : 0;
    *was_dtype = static_cast<int>(at::autocast::get_autocast_dtype(device));
    at::autocast::set_autocast_dtype(device, at::kBFloat16);
    at::autocast::set_autocast_enabled(device, true);
    at::autocast::increment_nesting();
    return 0;
  } catch (...) {
    return 1;
  }
}

// Leaves the region: restores the enabled state and dtype from before, and empties the
// cache of weights cast to the lower precision when the outermost region ends (as
// PyTorch does, so that the next step casts the updated weights). Returns 0, or 1 when
// libtorch refused.
int unbolt_autocast_leave(int cuda, int was_enabled, int was_dtype) {
  try {
    const at::DeviceType device = device_of(cuda);
    if (at::autocast::decrement_nesting() == 0) {
      at::autocast::clear_cache();
    }
    at::autocast::set_autocast_enabled(device, was_enabled != 0);
    at::autocast::set_autocast_dtype(device, static_cast<at::ScalarType>(was_dtype));
    return 0;
  } catch (...) {
    return 1;
  }
}

}  // extern "C"
