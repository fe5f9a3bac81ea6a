// superodom-plugin-process FD: hosts one out-of-process plugin instance on socket FD
// (core/host/plugin_process.h). Started by the host, never by hand.
#include "core/host/plugin_process.h"

#include <cstdio>
#include <cstdlib>
#include <cstring>

int main(int argc, char** argv) {
  if (argc != 2 || !*argv[1] || std::strspn(argv[1], "0123456789") != std::strlen(argv[1])) {
    std::fprintf(stderr,
                 "superodom-plugin-process: started by the superodom host for a plugin with "
                 "\"isolation\": \"process\"; not for use by hand\n");
    return 2;
  }
  return superodom::runPluginProcess(std::atoi(argv[1]));
}
