# Injected into every interface-package build with -DCMAKE_PROJECT_INCLUDE.
#
# The ROS 2 wheels export CMake targets (<pkg>::<pkg>__rosidl_generator_py, ...) whose
# INTERFACE_INCLUDE_DIRECTORIES still name the wheel builder's Python
# (/opt/python/cp311-cp311/...). CMake refuses to generate with a missing include directory.
# At the end of configure, replace those entries with this machine's Python and NumPy include
# directories. Nothing outside the build tree is touched.
find_package(Python3 REQUIRED COMPONENTS Interpreter Development NumPy)

function(grasp_eval_fix_wheel_includes)
  get_property(_targets DIRECTORY PROPERTY IMPORTED_TARGETS)
  foreach(_target IN LISTS _targets)
    get_target_property(_dirs ${_target} INTERFACE_INCLUDE_DIRECTORIES)
    if(NOT _dirs)
      continue()
    endif()
    set(_fixed "")
    set(_changed FALSE)
    foreach(_dir IN LISTS _dirs)
      if(_dir MATCHES "^/opt/python/")
        set(_changed TRUE)
        if(_dir MATCHES "numpy")
          list(APPEND _fixed ${Python3_NumPy_INCLUDE_DIRS})
        else()
          list(APPEND _fixed ${Python3_INCLUDE_DIRS})
        endif()
      else()
        list(APPEND _fixed "${_dir}")
      endif()
    endforeach()
    if(_changed)
      list(REMOVE_DUPLICATES _fixed)
      set_target_properties(${_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_fixed}")
    endif()
  endforeach()
endfunction()

cmake_language(DEFER DIRECTORY ${CMAKE_SOURCE_DIR} CALL grasp_eval_fix_wheel_includes)
