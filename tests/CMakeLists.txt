find_package(GTest REQUIRED)
include(GoogleTest)

# Each area has its own suite; an area's folder owns its CMakeLists.txt.
foreach(area core plant strategies db runtime server cli report analysis sweep can docs)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${area}/CMakeLists.txt)
    add_subdirectory(${area})
  endif()
endforeach()
