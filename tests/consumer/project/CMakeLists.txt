# A robot stack's view of mmnav: find the installed package and link mmnav::core
# (consumer: a profile; online_consumer: scans and poses in, plans out).
cmake_minimum_required(VERSION 3.20)
project(mmnav_consumer LANGUAGES C CXX)
find_package(mmnav REQUIRED)
add_executable(consumer main.cpp)
target_link_libraries(consumer PRIVATE mmnav::core)
add_executable(online_consumer online.cpp)
target_link_libraries(online_consumer PRIVATE mmnav::core)
