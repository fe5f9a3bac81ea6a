// Test-only plugin whose constructor throws: the C++ helper's exception barrier must turn this
// into a create failure carrying the exception's message.
#include <superodom/plugin.hpp>

#include <stdexcept>

class ThrowingCreatePlugin : public superodom::Plugin {
 public:
  ThrowingCreatePlugin(const superodom::Host&, const std::string& params) {
    throw std::runtime_error("refusing to start: params were " + params);
  }
};

SUPERODOM_REGISTER_PLUGIN(ThrowingCreatePlugin, "throwing_create", "0.0.1",
                          "test: constructor throws", SOD_MEAS_IMU, SOD_FACTOR_RELATIVE_POSE)
