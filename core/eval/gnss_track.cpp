// `superodom gnss-track`: NavSatFix messages to a local ENU trajectory in TUM format, e.g. to
// compare an estimate against GNSS with `superodom eval --align posyaw`.
#include <GeographicLib/LocalCartesian.hpp>
#include <cmath>
#include <exception>

#include "core/eval/eval_command.h"
#include "core/io/rosbag_source.h"
#include "core/io/trajectory_io.h"

namespace superodom {

int runGnssTrack(const std::string& bag, const std::string& topic, const std::string& out_tum,
                 std::ostream& err) {
  try {
    const auto fixes = readNavSatFixes(bag, topic);
    std::vector<StampedPose> track;
    size_t skipped = 0;
    bool have_origin = false;
    GeographicLib::LocalCartesian enu;  // WGS-84 ellipsoid; E = x, N = y, U = z [m]
    for (const auto& f : fixes) {
      const GnssData& g = f.fix;
      // status < 0 is STATUS_NO_FIX; non-finite or out-of-range coordinates are unusable.
      if (g.status < SOD_GNSS_FIX || !std::isfinite(g.latitude_deg) ||
          !std::isfinite(g.longitude_deg) || !std::isfinite(g.altitude_m) ||
          std::abs(g.latitude_deg) > 90.0 || std::abs(g.longitude_deg) > 180.0) {
        ++skipped;
        continue;
      }
      if (!have_origin) {
        enu.Reset(g.latitude_deg, g.longitude_deg, g.altitude_m);
        have_origin = true;
      }
      StampedPose sp;
      sp.t = f.t;
      enu.Forward(g.latitude_deg, g.longitude_deg, g.altitude_m, sp.p.x(), sp.p.y(), sp.p.z());
      track.push_back(sp);
    }
    if (track.empty()) {
      err << "gnss-track: " << bag << ": no usable fix on " << topic << " (" << fixes.size()
          << " messages, all without a fix)\n";
      return 1;
    }
    writeTumTrajectory(out_tum, track);
    if (skipped > 0) {
      err << "gnss-track: skipped " << skipped << " of " << fixes.size()
          << " fixes without a valid position\n";
    }
    return 0;
  } catch (const std::exception& e) {
    err << "gnss-track: " << e.what() << "\n";
    return 1;
  }
}

}  // namespace superodom
