# tests/<module>/: one folder per module. Labels: unit (default), integration, long.
superodom_add_subdirectories()
