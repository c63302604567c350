add_subdirectory(util)
add_subdirectory(geometry)
add_subdirectory(segment)
add_subdirectory(pose)
