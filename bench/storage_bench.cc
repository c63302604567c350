// Storage benchmark: sustained write rate of the SQLite store (WAL, batched
// transactions), frames of 2 and 4 people with 17 joints each, into a real
// file in the temporary directory; the clock includes the final Flush, so
// every pose counted is committed.
// Run: build/bench/storage_bench --benchmark_repetitions=3 --benchmark_report_aggregates_only
#include <filesystem>

#include <benchmark/benchmark.h>
#include <unistd.h>

#include "storage/sqlite_store.h"

namespace voxcap {
namespace {

void BM_SqliteWritePoses(benchmark::State& state) {
  const int people = static_cast<int>(state.range(0));
  const std::string path = (std::filesystem::temp_directory_path() /
                            ("voxcap_storage_bench_" + std::to_string(::getpid()) + ".db"))
                               .string();
  std::filesystem::remove(path);
  auto store = SqliteStore::Open(path, {});
  if (!store.ok()) std::abort();
  const int64_t session = *(*store)->CreateSession({});
  FrameRecord proto;
  proto.session = session;
  proto.timings_json = R"({"decode_ms":7.4,"segment_ms":2.1,"carve_ms":0.5,"label_ms":0.4})";
  for (int p = 1; p <= people; ++p) {
    PoseRecord pose;
    pose.track = p;
    pose.joints.assign(17 * 3, 0.5f);
    pose.confidence.assign(17, 0.9f);
    pose.voxels = 2000;
    proto.poses.push_back(pose);
  }
  int64_t f = 0;
  for (auto _ : state) {
    FrameRecord r = proto;
    r.frame = f;
    r.timestamp_us = f * 33333;
    ++f;
    if (!(*store)->Append(std::move(r)).ok()) std::abort();
  }
  if (!(*store)->Flush().ok()) std::abort();
  state.SetItemsProcessed(state.iterations() * people);  // poses per second
  state.counters["frames_per_s"] = benchmark::Counter(static_cast<double>(state.iterations()),
                                                      benchmark::Counter::kIsRate);
  store->reset();
  std::filesystem::remove(path);
  std::filesystem::remove(path + "-wal");
  std::filesystem::remove(path + "-shm");
}
BENCHMARK(BM_SqliteWritePoses)->Arg(2)->Arg(4)->ArgName("people")->UseRealTime()->MinTime(2.0);

}  // namespace
}  // namespace voxcap

BENCHMARK_MAIN();
