// The download plan's set cover by hand.
#include "underloc/workflows/plan.h"

#include <gtest/gtest.h>

namespace underloc::workflows {
namespace {

TEST(Plan, GreedyCoverByHand) {
  // db 1 is a positive of queries 0, 1, 2; db 3 of query 3; query 4 has none.
  const auto gt = eval::GroundTruth::FromPositives({{0, 1}, {1}, {1, 2}, {3}, {}}, 5);
  std::vector<std::size_t> gains;
  const auto cover = GreedyCover(gt, &gains);
  EXPECT_EQ(cover, (std::vector<int>{1, 3}));
  EXPECT_EQ(gains, (std::vector<std::size_t>{3, 1}));
  // Ties go to the lower row.
  const auto tie = eval::GroundTruth::FromPositives({{2, 0}}, 3);
  EXPECT_EQ(GreedyCover(tie), (std::vector<int>{0}));
  EXPECT_TRUE(GreedyCover(eval::GroundTruth::FromPositives({{}, {}}, 2)).empty());
}

}  // namespace
}  // namespace underloc::workflows
