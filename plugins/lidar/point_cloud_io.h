// Reading PLY/PCD clouds and writing the map as binary PCD (PCL io).
#pragma once

#include "se3.h"

#include <string>
#include <vector>

namespace superodom {
namespace lidar {

// Loads the x, y, z fields of a .ply or .pcd file [m]; non-finite points are dropped.
// Throws std::runtime_error naming the file when it is missing, unreadable or empty.
std::vector<Vec3> loadPointCloud(const std::string& path);

// Writes binary PCD to path + ".tmp" and renames it onto path, so a reader never sees a
// half-written map. Throws std::runtime_error on failure.
void savePointCloudPcd(const std::string& path, const std::vector<Vec3>& points);

}  // namespace lidar
}  // namespace superodom
