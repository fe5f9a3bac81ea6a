// Test-only shared library without the superodom entry symbol.
extern "C" __attribute__((visibility("default"))) int some_other_library_function(void) {
  return 42;
}
