# plugins/<name>/: odometry plugins. Each includes sdk/ only (never core/) and is built with
# superodom_add_plugin().
superodom_add_subdirectories()
