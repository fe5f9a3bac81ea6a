// The resolved deployment (defaults filled in, variables substituted, paths absolute,
// extrinsics as translation + unit quaternion) written back as JSON. parseDeployment() of the
// result gives the same Deployment; `superodom validate --print` shows it.
#pragma once

#include "core/config/deployment.h"

#include <string>

namespace superodom {

// Pretty JSON (2-space indent) in the schema of docs/deployment.md. Every key is written, so the
// output documents the effective value of each default. A "$" in a string value that could start
// a `${` reference is escaped as `$${` so that re-reading does not substitute again.
std::string deploymentToJson(const Deployment& deployment);

}  // namespace superodom
