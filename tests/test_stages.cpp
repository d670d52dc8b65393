#include <gtest/gtest.h>
#include "ssvis/render.hpp"
TEST(Placeholder, Compiles) { EXPECT_EQ(std::string(ssvis::method_name(ssvis::Method::Depth)), "depth"); }
