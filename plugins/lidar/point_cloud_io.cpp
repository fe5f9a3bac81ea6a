#include "point_cloud_io.h"

#include <pcl/console/print.h>
#include <pcl/io/pcd_io.h>
#include <pcl/io/ply_io.h>
#include <pcl/point_types.h>

#include <cctype>
#include <cstdio>
#include <filesystem>
#include <stdexcept>

namespace superodom {
namespace lidar {

std::vector<Vec3> loadPointCloud(const std::string& path) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (!fs::is_regular_file(path, ec))
    throw std::runtime_error("cannot read point cloud '" + path + "': no such file");
  std::string ext = fs::path(path).extension().string();
  for (auto& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  pcl::PointCloud<pcl::PointXYZ> cloud;
  int rc = -1;
  if (ext != ".pcd" && ext != ".ply")
    throw std::runtime_error("cannot read point cloud '" + path +
                             "': unknown extension (expected .ply or .pcd)");
  // PCL prints its own diagnostics to stderr; the caller gets one exception message instead.
  const pcl::console::VERBOSITY_LEVEL level = pcl::console::getVerbosityLevel();
  pcl::console::setVerbosityLevel(pcl::console::L_ALWAYS);
  rc = ext == ".pcd" ? pcl::io::loadPCDFile(path, cloud) : pcl::io::loadPLYFile(path, cloud);
  pcl::console::setVerbosityLevel(level);
  if (rc < 0) throw std::runtime_error("cannot read point cloud '" + path + "': parse error");
  std::vector<Vec3> out;
  out.reserve(cloud.size());
  for (const auto& p : cloud.points) {
    const Vec3 v(p.x, p.y, p.z);
    if (v.allFinite()) out.push_back(v);
  }
  if (out.empty()) throw std::runtime_error("point cloud '" + path + "' has no finite points");
  return out;
}

void savePointCloudPcd(const std::string& path, const std::vector<Vec3>& points) {
  pcl::PointCloud<pcl::PointXYZ> cloud;
  cloud.reserve(points.size());
  for (const auto& p : points)
    cloud.push_back(pcl::PointXYZ(static_cast<float>(p.x()), static_cast<float>(p.y()),
                                  static_cast<float>(p.z())));
  cloud.width = static_cast<uint32_t>(cloud.size());
  cloud.height = 1;
  const std::string tmp = path + ".tmp";
  if (cloud.empty() || pcl::io::savePCDFileBinary(tmp, cloud) < 0)
    throw std::runtime_error("cannot write map '" + tmp + "'" +
                             (cloud.empty() ? std::string(": the map is empty") : ""));
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec)
    throw std::runtime_error("cannot rename '" + tmp + "' to '" + path + "': " + ec.message());
}

}  // namespace lidar
}  // namespace superodom
