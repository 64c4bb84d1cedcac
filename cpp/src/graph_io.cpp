// Binary graph files: save_graph() / load_graph().
//
// Layout (little-endian), documented in docs/planner.md:
//   "MMNAVGRF" | u32 version | u32 0x01020304 (byte-order mark)
//   header, robot profile, graph config, arrays (see write_body())
//   u64 FNV-1a hash of every preceding byte
#include "mmnav/footprint.hpp"
#include "mmnav/graph.hpp"
#include "mmnav/validation.hpp"

#include <cstring>
#include <fstream>
#include <iterator>
#include <string>

namespace mmnav {

namespace {

constexpr char kMagic[8] = {'M', 'M', 'N', 'A', 'V', 'G', 'R', 'F'};
constexpr std::uint32_t kVersion = 2;  // 2: GraphConfig::headings, 32-bit heading masks
constexpr std::uint32_t kBom = 0x01020304u;

std::uint64_t fnv1a(const char* p, std::size_t n) {
  std::uint64_t h = 1469598103934665603ULL;
  for (std::size_t i = 0; i < n; ++i) {
    h ^= static_cast<unsigned char>(p[i]);
    h *= 1099511628211ULL;
  }
  return h;
}

struct Writer {
  std::string buf;
  template <class T>
  void put(const T& v) {
    buf.append(reinterpret_cast<const char*>(&v), sizeof(T));
  }
  void bytes(const void* p, std::size_t n) { buf.append(static_cast<const char*>(p), n); }
  void str(const std::string& s) {
    put(static_cast<std::uint32_t>(s.size()));
    bytes(s.data(), s.size());
  }
};

struct Reader {
  const std::string& path;
  const char* p;
  std::size_t n, at = 0;
  [[noreturn]] void truncated(const char* what) const {
    validation::fail("graph file '" + path + "' is truncated or corrupt: cannot read " + what + " at byte " +
                     std::to_string(at));
  }
  template <class T>
  T get(const char* what) {
    if (n - at < sizeof(T)) truncated(what);
    T v;
    std::memcpy(&v, p + at, sizeof(T));
    at += sizeof(T);
    return v;
  }
  void bytes(void* out, std::size_t count, const char* what) {
    if (count > n - at) truncated(what);
    if (count) std::memcpy(out, p + at, count);
    at += count;
  }
  std::string str(const char* what) {
    const auto len = get<std::uint32_t>(what);
    if (len > n - at) truncated(what);
    std::string s(p + at, len);
    at += len;
    return s;
  }
};

void write_config(Writer& w, const GraphConfig& c) {
  for (double v : {c.collision_weight, c.distance_weight, c.slope_weight, c.collision_penalty, c.collision_decay,
                   c.clearance_search_radius, c.obstacle_margin, c.obstacle_min_height, c.aerial_resolution,
                   c.aerial_min_altitude, c.aerial_max_altitude})
    w.put(v);
  w.put(static_cast<std::int32_t>(c.num_threads));
  w.put(static_cast<std::int32_t>(c.headings));
}

GraphConfig read_config(Reader& r) {
  GraphConfig c;
  for (double* v : {&c.collision_weight, &c.distance_weight, &c.slope_weight, &c.collision_penalty,
                    &c.collision_decay, &c.clearance_search_radius, &c.obstacle_margin, &c.obstacle_min_height,
                    &c.aerial_resolution, &c.aerial_min_altitude, &c.aerial_max_altitude})
    *v = r.get<double>("graph config");
  c.num_threads = r.get<std::int32_t>("graph config");
  c.headings = r.get<std::int32_t>("graph config");
  return c;
}

void write_robot(Writer& w, const RobotProfile& rp) {
  w.str(rp.name);
  for (double v : {rp.length, rp.width, rp.height, rp.max_step, rp.max_slope, rp.max_speed, rp.max_yaw_rate,
                   rp.min_turning_radius})
    w.put(v);
  for (bool b : {rp.unicycle, rp.omnidirectional, rp.aerial}) w.put(static_cast<std::uint8_t>(b));
}

RobotProfile read_robot(Reader& r) {
  RobotProfile rp;
  rp.name = r.str("robot name");
  for (double* v : {&rp.length, &rp.width, &rp.height, &rp.max_step, &rp.max_slope, &rp.max_speed,
                    &rp.max_yaw_rate, &rp.min_turning_radius})
    *v = r.get<double>("robot profile");
  for (bool* b : {&rp.unicycle, &rp.omnidirectional, &rp.aerial}) *b = r.get<std::uint8_t>("robot profile") != 0;
  return rp;
}

}  // namespace

void save_graph(const TraversabilityGraph& g, const std::string& path) {
  g.check();
  Writer w;
  w.bytes(kMagic, sizeof(kMagic));
  w.put(kVersion);
  w.put(kBom);
  w.put(static_cast<std::uint8_t>(g.kind));
  w.put(static_cast<std::int32_t>(g.num_dirs));
  for (double v : {g.resolution, g.x0, g.y0, g.z0}) w.put(v);
  for (int v : {g.nx, g.ny, g.nz}) w.put(static_cast<std::int32_t>(v));
  const std::int64_t V = g.num_vertices(), M = g.obstacles.rows();
  w.put(V);
  w.put(M);
  write_robot(w, g.robot);
  write_config(w, g.config);
  w.bytes(g.positions.data(), sizeof(double) * 3 * V);
  w.bytes(g.cost.data(), sizeof(double) * V);
  w.bytes(g.slope.data(), sizeof(double) * V);
  w.bytes(g.normals.data(), sizeof(double) * 3 * V);
  w.bytes(g.clearance.data(), sizeof(double) * V);
  w.bytes(g.heading_mask.data(), sizeof(std::uint32_t) * g.heading_mask.size());
  w.bytes(g.neighbors.data(), sizeof(std::int32_t) * g.neighbors.size());
  w.bytes(g.vertex_cell.data(), sizeof(int) * V);
  w.bytes(g.cell_start.data(), sizeof(int) * g.cell_start.size());
  w.bytes(g.obstacles.data(), sizeof(double) * 3 * M);
  w.put(fnv1a(w.buf.data(), w.buf.size()));
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) validation::fail("cannot open graph file '" + path + "' for writing");
  out.write(w.buf.data(), static_cast<std::streamsize>(w.buf.size()));
  if (!out) validation::fail("failed writing graph file '" + path + "'");
}

TraversabilityGraph load_graph(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) validation::fail("graph file '" + path + "' does not exist or cannot be read");
  const std::string data((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const std::size_t hdr = sizeof(kMagic) + 8;
  if (data.size() < hdr + 8 || std::memcmp(data.data(), kMagic, sizeof(kMagic)) != 0)
    validation::fail("graph file '" + path + "' is not an mmnav graph (bad magic)");
  Reader r{path, data.data(), data.size() - 8};
  r.at = sizeof(kMagic);
  const auto version = r.get<std::uint32_t>("version");
  if (version != kVersion)
    validation::fail("graph file '" + path + "' has format version " + std::to_string(version) + ", this build reads " +
                     std::to_string(kVersion));
  if (r.get<std::uint32_t>("byte-order mark") != kBom)
    validation::fail("graph file '" + path + "' was written with a different byte order");
  std::uint64_t stored;
  std::memcpy(&stored, data.data() + data.size() - 8, 8);
  if (stored != fnv1a(data.data(), data.size() - 8))
    validation::fail("graph file '" + path + "' is corrupt: checksum mismatch");

  TraversabilityGraph g;
  const auto kind = r.get<std::uint8_t>("kind");
  if (kind > 1) validation::fail("graph file '" + path + "' has an unknown graph kind " + std::to_string(kind));
  g.kind = static_cast<GraphKind>(kind);
  g.num_dirs = r.get<std::int32_t>("num_dirs");
  if (g.num_dirs != 8 && g.num_dirs != 16 && g.num_dirs != 32 && g.num_dirs != 26) validation::fail("graph file '" + path + "' has num_dirs " + std::to_string(g.num_dirs));
  g.resolution = r.get<double>("resolution");
  g.x0 = r.get<double>("x0");
  g.y0 = r.get<double>("y0");
  g.z0 = r.get<double>("z0");
  g.nx = r.get<std::int32_t>("nx");
  g.ny = r.get<std::int32_t>("ny");
  g.nz = r.get<std::int32_t>("nz");
  const auto V = r.get<std::int64_t>("vertex count");
  const auto M = r.get<std::int64_t>("obstacle count");
  const long long ncell = static_cast<long long>(g.nx) * g.ny * g.nz;
  const std::size_t left = r.n - r.at;
  if (V < 0 || M < 0 || g.nx < 0 || g.ny < 0 || g.nz < 0 || static_cast<std::uint64_t>(V) > left ||
      static_cast<std::uint64_t>(M) > left || static_cast<std::uint64_t>(ncell) > left)
    validation::fail("graph file '" + path + "' is corrupt: sizes do not fit the file");
  g.robot = read_robot(r);
  g.config = read_config(r);
  g.positions.resize(V, 3);
  r.bytes(g.positions.data(), sizeof(double) * 3 * V, "positions");
  g.cost.resize(V);
  r.bytes(g.cost.data(), sizeof(double) * V, "cost");
  g.slope.resize(V);
  r.bytes(g.slope.data(), sizeof(double) * V, "slope");
  g.normals.resize(V, 3);
  r.bytes(g.normals.data(), sizeof(double) * 3 * V, "normals");
  g.clearance.resize(V);
  r.bytes(g.clearance.data(), sizeof(double) * V, "clearance");
  g.heading_mask.resize(static_cast<std::size_t>(V));
  r.bytes(g.heading_mask.data(), sizeof(std::uint32_t) * static_cast<std::size_t>(V), "heading_mask");
  g.neighbors.resize(static_cast<std::size_t>(V) * g.num_dirs);
  r.bytes(g.neighbors.data(), sizeof(std::int32_t) * g.neighbors.size(), "neighbors");
  g.vertex_cell.resize(V);
  r.bytes(g.vertex_cell.data(), sizeof(int) * V, "vertex_cell");
  g.cell_start.resize(ncell + 1);
  r.bytes(g.cell_start.data(), sizeof(int) * (ncell + 1), "cell_start");
  g.obstacles.resize(M, 3);
  r.bytes(g.obstacles.data(), sizeof(double) * 3 * M, "obstacles");
  if (r.at != r.n) validation::fail("graph file '" + path + "' has " + std::to_string(r.n - r.at) + " unexpected trailing bytes");
  try {
    g.robot.validate();
    g.config.validate();
    g.check();
  } catch (const std::invalid_argument& e) {
    validation::fail("graph file '" + path + "' is inconsistent: " + e.what());
  }
  g.finalize();
  return g;
}

}  // namespace mmnav
