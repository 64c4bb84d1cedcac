// Point cloud file I/O through PCL, with the input checks PCL lacks.
//
// PCL's PCDReader and PLYReader print to the console and may crash, loop or
// return garbage on corrupt files.  Each reader below therefore parses the
// header itself first and checks what PCL would otherwise trust blindly:
//   PCD: keywords, FIELDS/SIZE/TYPE/COUNT agreement, field types and sizes,
//        x/y/z present, WIDTH*HEIGHT == POINTS, DATA kind, and the body: the
//        byte count for binary, the LZF block sizes for binary_compressed,
//        the line and token counts (numeric x/y/z) for ascii.
//   PLY: magic, format, elements and property types, x/y/z scalar vertex
//        properties, the byte count for binary, line/token counts for ascii.
// Only then is the file handed to PCL, and its result is checked again
// before the x/y/z columns are converted to float64.
#include "mmnav/cloud_io.hpp"

#include "pcl_quiet.hpp"

#include <pcl/PCLPointCloud2.h>
#include <pcl/exceptions.h>
#include <pcl/io/pcd_io.h>
#include <pcl/io/ply_io.h>

#include <algorithm>
#include <array>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>
#include <string>
#include <string_view>
#include <vector>

namespace mmnav {
namespace {

namespace fs = std::filesystem;

constexpr std::size_t kMaxHeaderBytes = 1 << 20;  // a header longer than 1 MiB is not a header
constexpr std::uint64_t kMaxPoints = std::uint64_t{1} << 34;  // ~1.7e10: beyond any real cloud

[[noreturn]] void fail(const std::string& path, const std::string& what) {
  throw std::invalid_argument("cloud file '" + path + "': " + what);
}

/// Checks that `path` is a readable, non-empty regular file; returns its size [bytes].
std::uint64_t check_regular_file(const std::string& path) {
  std::error_code ec;
  const fs::file_status st = fs::status(path, ec);
  if (ec || !fs::exists(st)) throw FileNotFound("cloud file not found: '" + path + "'");
  if (fs::is_directory(st)) fail(path, "is a directory, not a file");
  if (!fs::is_regular_file(st)) fail(path, "is not a regular file");
  const std::uint64_t size = fs::file_size(path, ec);
  if (ec) fail(path, "cannot read its size (" + ec.message() + ")");
  if (size == 0) fail(path, "file is empty (0 bytes)");
  std::ifstream probe(path, std::ios::binary);
  if (!probe) fail(path, "cannot be opened for reading");
  return size;
}

/// The first min(size, max_bytes) bytes of the file.
std::string read_bytes(const std::string& path, std::uint64_t offset, std::uint64_t count) {
  std::ifstream in(path, std::ios::binary);
  if (!in) fail(path, "cannot be opened for reading");
  in.seekg(static_cast<std::streamoff>(offset));
  std::string out(count, '\0');
  in.read(out.data(), static_cast<std::streamsize>(count));
  out.resize(static_cast<std::size_t>(in.gcount()));
  return out;
}

std::vector<std::string_view> split_ws(std::string_view line) {
  std::vector<std::string_view> out;
  std::size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && (line[i] == ' ' || line[i] == '\t' || line[i] == '\r')) ++i;
    if (i >= line.size()) break;
    std::size_t j = i;
    while (j < line.size() && line[j] != ' ' && line[j] != '\t' && line[j] != '\r') ++j;
    out.push_back(line.substr(i, j - i));
    i = j;
  }
  return out;
}

std::string shown(std::string_view s) {
  std::string out = "'";
  for (char c : s.substr(0, 40)) out += std::isprint(static_cast<unsigned char>(c)) ? c : '?';
  if (s.size() > 40) out += "...";
  return out + "'";
}

/// Parses a whole token as an unsigned integer, or returns false.
bool parse_uint(std::string_view tok, std::uint64_t& out) {
  if (tok.empty()) return false;
  const auto* end = tok.data() + tok.size();
  auto [ptr, ec] = std::from_chars(tok.data(), end, out);
  return ec == std::errc() && ptr == end;
}

/// Parses a whole token as a floating-point number ("nan", "inf" accepted;
/// locale independent), or returns false.
bool parse_real(std::string_view tok, double& out) {
  if (!tok.empty() && tok.front() == '+') tok.remove_prefix(1);
  if (tok.empty()) return false;
  const auto* end = tok.data() + tok.size();
  auto [ptr, ec] = std::from_chars(tok.data(), end, out);
  if (ec == std::errc::result_out_of_range) {  // denormal or huge: still a number
    out = 0.0;
    return ptr == end;
  }
  return ec == std::errc() && ptr == end;
}

std::string lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

/// Splits `text` into lines; calls f(line_without_newline, offset_after_newline,
/// has_newline) until f returns false.
template <typename F>
void for_each_line(std::string_view text, std::size_t start, F&& f) {
  std::size_t pos = start;
  while (pos < text.size()) {
    const std::size_t nl = text.find('\n', pos);
    const bool has_nl = nl != std::string_view::npos;
    const std::size_t end = has_nl ? nl : text.size();
    if (!f(text.substr(pos, end - pos), has_nl ? nl + 1 : text.size(), has_nl)) return;
    pos = has_nl ? nl + 1 : text.size();
  }
}

// ------------------------------------------------------------------ field conversion

/// Reads one scalar of PCL datatype `dt` at `p` as double.
double read_scalar(const std::uint8_t* p, std::uint8_t dt) {
  switch (dt) {
    case pcl::PCLPointField::INT8: { std::int8_t v; std::memcpy(&v, p, 1); return v; }
    case pcl::PCLPointField::UINT8: { std::uint8_t v; std::memcpy(&v, p, 1); return v; }
    case pcl::PCLPointField::INT16: { std::int16_t v; std::memcpy(&v, p, 2); return v; }
    case pcl::PCLPointField::UINT16: { std::uint16_t v; std::memcpy(&v, p, 2); return v; }
    case pcl::PCLPointField::INT32: { std::int32_t v; std::memcpy(&v, p, 4); return v; }
    case pcl::PCLPointField::UINT32: { std::uint32_t v; std::memcpy(&v, p, 4); return v; }
    case pcl::PCLPointField::INT64: { std::int64_t v; std::memcpy(&v, p, 8); return static_cast<double>(v); }
    case pcl::PCLPointField::UINT64: { std::uint64_t v; std::memcpy(&v, p, 8); return static_cast<double>(v); }
    case pcl::PCLPointField::FLOAT32: { float v; std::memcpy(&v, p, 4); return v; }
    case pcl::PCLPointField::FLOAT64: { double v; std::memcpy(&v, p, 8); return v; }
    default: return std::numeric_limits<double>::quiet_NaN();
  }
}

std::size_t datatype_size(std::uint8_t dt) {
  switch (dt) {
    case pcl::PCLPointField::INT8: case pcl::PCLPointField::UINT8: return 1;
    case pcl::PCLPointField::INT16: case pcl::PCLPointField::UINT16: return 2;
    case pcl::PCLPointField::INT32: case pcl::PCLPointField::UINT32: case pcl::PCLPointField::FLOAT32: return 4;
    case pcl::PCLPointField::INT64: case pcl::PCLPointField::UINT64: case pcl::PCLPointField::FLOAT64: return 8;
    default: return 0;
  }
}

/// Copies the x, y, z fields of a PCL blob into (N,3) float64, checking that
/// the blob really holds what the header promised.
Points3 blob_to_points(const std::string& path, const pcl::PCLPointCloud2& blob, std::uint64_t expected) {
  const std::uint64_t n = std::uint64_t{blob.width} * blob.height;
  if (n != expected)
    fail(path, "PCL read " + std::to_string(n) + " points, the header declares " + std::to_string(expected));
  std::array<const pcl::PCLPointField*, 3> xyz{nullptr, nullptr, nullptr};
  const char* names[3] = {"x", "y", "z"};
  for (const auto& f : blob.fields)
    for (int k = 0; k < 3; ++k)
      if (f.name == names[k]) xyz[k] = &f;
  for (int k = 0; k < 3; ++k) {
    if (!xyz[k]) fail(path, std::string("PCL found no '") + names[k] + "' field");
    const std::size_t sz = datatype_size(xyz[k]->datatype);
    if (sz == 0 || std::uint64_t{xyz[k]->offset} + sz > blob.point_step)
      fail(path, std::string("PCL returned an unusable '") + names[k] + "' field");
  }
  if (blob.point_step == 0 || blob.data.size() < n * blob.point_step)
    fail(path, "PCL returned " + std::to_string(blob.data.size()) + " data bytes, expected " +
                   std::to_string(n * blob.point_step));
  Points3 out(static_cast<Eigen::Index>(n), 3);
  const std::uint8_t* base = blob.data.data();
  for (std::uint64_t i = 0; i < n; ++i) {
    const std::uint8_t* rec = base + i * blob.point_step;
    for (int k = 0; k < 3; ++k)
      out(static_cast<Eigen::Index>(i), k) = read_scalar(rec + xyz[k]->offset, xyz[k]->datatype);
  }
  return out;
}

// ------------------------------------------------------------------ PCD header

struct PcdField {
  std::string name;
  char type = 'F';
  std::uint64_t size = 4;
  std::uint64_t count = 1;
};

struct PcdHeader {
  std::vector<PcdField> fields;
  std::uint64_t points = 0;
  PcdEncoding encoding = PcdEncoding::Ascii;
  std::uint64_t data_offset = 0;  // [bytes] first byte after the DATA line
  std::uint64_t point_size = 0;   // [bytes] one packed record
  int xyz[3] = {-1, -1, -1};      // field index of x, y, z
};

PcdHeader parse_pcd_header(const std::string& path, const std::string& head, std::uint64_t file_size) {
  PcdHeader h;
  bool have_fields = false, have_size = false, have_type = false, have_count = false;
  bool have_width = false, have_height = false, have_points = false, have_data = false;
  std::uint64_t width = 0, height = 1;
  int line_no = 0;
  auto bad = [&](const std::string& what) { fail(path, "PCD header line " + std::to_string(line_no) + ": " + what); };
  auto expect_per_field = [&](const std::vector<std::string_view>& tok, const char* key) {
    if (!have_fields) bad(std::string(key) + " before FIELDS");
    if (tok.size() - 1 != h.fields.size())
      bad(std::string(key) + " has " + std::to_string(tok.size() - 1) + " entries but FIELDS has " +
          std::to_string(h.fields.size()));
  };
  for_each_line(head, 0, [&](std::string_view line, std::size_t next, bool has_nl) {
    ++line_no;
    const auto tok = split_ws(line);
    // PCL's header parser ends the header at a line of only spaces, tabs or
    // '\r' (an empty line is fine), then reads the body with no POINTS and
    // crashes (found by fuzz_pcd): refuse such a line here.
    if (tok.empty() && !line.empty()) bad("holds only whitespace, which PCL's reader cannot parse; remove the line");
    if (tok.empty() || tok[0].front() == '#') {
      if (!has_nl) bad("header ends before the DATA line");
      return true;
    }
    const std::string key = std::string(tok[0]);
    if (key == "VERSION") {
      // any version string: PCL reads 0.5 to 0.7 alike for x/y/z
    } else if (key == "FIELDS" || key == "COLUMNS") {
      if (have_fields) bad("FIELDS given twice");
      if (tok.size() < 2) bad("FIELDS lists no field");
      for (std::size_t i = 1; i < tok.size(); ++i) {
        PcdField f;
        f.name = std::string(tok[i]);
        if (f.name != "_")
          for (const auto& g : h.fields)
            if (g.name == f.name) bad("field '" + f.name + "' appears twice");
        h.fields.push_back(f);
      }
      have_fields = true;
    } else if (key == "SIZE") {
      expect_per_field(tok, "SIZE");
      for (std::size_t i = 1; i < tok.size(); ++i) {
        std::uint64_t s = 0;
        if (!parse_uint(tok[i], s) || (s != 1 && s != 2 && s != 4 && s != 8))
          bad("SIZE of field '" + h.fields[i - 1].name + "' must be 1, 2, 4 or 8 bytes, got " + shown(tok[i]));
        h.fields[i - 1].size = s;
      }
      have_size = true;
    } else if (key == "TYPE") {
      expect_per_field(tok, "TYPE");
      for (std::size_t i = 1; i < tok.size(); ++i) {
        if (tok[i] != "F" && tok[i] != "I" && tok[i] != "U")
          bad("TYPE of field '" + h.fields[i - 1].name + "' must be F, I or U, got " + shown(tok[i]));
        h.fields[i - 1].type = tok[i][0];
      }
      have_type = true;
    } else if (key == "COUNT") {
      expect_per_field(tok, "COUNT");
      for (std::size_t i = 1; i < tok.size(); ++i) {
        std::uint64_t c = 0;
        if (!parse_uint(tok[i], c) || c == 0 || c > 1000000)
          bad("COUNT of field '" + h.fields[i - 1].name + "' must be in [1, 1e6], got " + shown(tok[i]));
        h.fields[i - 1].count = c;
      }
      have_count = true;
    } else if (key == "WIDTH" || key == "HEIGHT" || key == "POINTS") {
      std::uint64_t v = 0;
      if (tok.size() != 2 || !parse_uint(tok[1], v) || v > kMaxPoints)
        bad(key + " must be one non-negative integer <= " + std::to_string(kMaxPoints) + ", got " +
            shown(line));
      if (key == "WIDTH") width = v, have_width = true;
      if (key == "HEIGHT") height = v, have_height = true;
      if (key == "POINTS") h.points = v, have_points = true;
    } else if (key == "VIEWPOINT") {
      double d = 0;
      if (tok.size() != 8) bad("VIEWPOINT needs 7 numbers (tx ty tz qw qx qy qz)");
      for (std::size_t i = 1; i < tok.size(); ++i)
        if (!parse_real(tok[i], d)) bad("VIEWPOINT entry " + shown(tok[i]) + " is not a number");
    } else if (key == "DATA") {
      if (tok.size() != 2) bad("DATA needs one of ascii, binary, binary_compressed");
      const std::string kind = lower(std::string(tok[1]));
      if (kind == "ascii") h.encoding = PcdEncoding::Ascii;
      else if (kind == "binary") h.encoding = PcdEncoding::Binary;
      else if (kind == "binary_compressed") h.encoding = PcdEncoding::BinaryCompressed;
      else bad("DATA must be ascii, binary or binary_compressed, got " + shown(tok[1]));
      h.data_offset = has_nl ? next : file_size;
      have_data = true;
      return false;
    } else {
      bad("unknown PCD header keyword " + shown(tok[0]) +
          (line_no == 1 ? " (is this a PCD file?)" : ""));
    }
    if (!has_nl) bad("header ends before the DATA line");
    return true;
  });
  if (!have_data) {
    if (head.size() >= kMaxHeaderBytes) fail(path, "no DATA line in the first 1 MiB: not a PCD header");
    fail(path, "PCD header has no DATA line (truncated header?)");
  }
  if (!have_fields) fail(path, "PCD header has no FIELDS line");
  if (!have_size) fail(path, "PCD header has no SIZE line");
  if (!have_type) fail(path, "PCD header has no TYPE line");
  if (!have_width) fail(path, "PCD header has no WIDTH line");
  (void)have_count;  // COUNT is optional: 1 per field
  (void)have_height; // HEIGHT is optional: 1
  if (!have_points) h.points = width * height;
  if (width * height != h.points)
    fail(path, "PCD header WIDTH*HEIGHT = " + std::to_string(width) + "*" + std::to_string(height) +
                   " does not equal POINTS = " + std::to_string(h.points));
  for (auto& f : h.fields) {
    if (f.type == 'F' && f.size != 4 && f.size != 8)
      fail(path, "PCD field '" + f.name + "' has TYPE F but SIZE " + std::to_string(f.size) + " (must be 4 or 8)");
    h.point_size += f.size * f.count;
  }
  const char* names[3] = {"x", "y", "z"};
  for (int k = 0; k < 3; ++k) {
    for (std::size_t i = 0; i < h.fields.size(); ++i)
      if (h.fields[i].name == names[k]) h.xyz[k] = static_cast<int>(i);
    if (h.xyz[k] < 0) {
      std::string list;
      for (const auto& f : h.fields) list += (list.empty() ? "" : " ") + f.name;
      fail(path, std::string("PCD has no '") + names[k] + "' field (FIELDS " + list + ")");
    }
    if (h.fields[h.xyz[k]].count != 1)
      fail(path, std::string("PCD field '") + names[k] + "' must have COUNT 1, got " +
                     std::to_string(h.fields[h.xyz[k]].count));
  }
  return h;
}

/// PCL's header parser does not stop at the DATA line: it goes on reading
/// lines, skipping empty ones and '#' comments, and takes every line whose
/// first word begins with a header keyword (FIELDS, SIZE, COUNT, POINTS, DATA,
/// ...) as more header, until the first line that is none of these.  Data
/// bytes that happen to read "COUNT /4 ..." or "SIZE 4 4 4 4" right after the
/// DATA line therefore re-declare the fields: PCL then reads garbage or
/// crashes (found by fuzz_pcd).  This walks the lines after the DATA line the
/// same way and refuses the file if PCL would read any of them as header.
/// Costs one line for a real file; only empty and comment lines make it read on.
void check_no_header_after_data(const std::string& path, const PcdHeader& h) {
  static constexpr std::string_view kKeywords[] = {"VERSION", "FIELDS", "COLUMNS", "SIZE",   "TYPE", "COUNT",
                                                   "WIDTH",   "HEIGHT", "VIEWPOINT", "POINTS", "DATA"};
  std::ifstream in(path, std::ios::binary);
  if (!in) fail(path, "cannot be opened for reading");
  in.seekg(static_cast<std::streamoff>(h.data_offset));
  const auto is_blank = [](int c) { return c == ' ' || c == '\t' || c == '\r' || c == '\v' || c == '\f'; };
  int line_no = 0;
  for (;;) {
    int c = in.get();
    if (c == EOF) return;
    ++line_no;
    if (c == '\n') continue;  // an empty line: PCL skips it
    while (is_blank(c)) c = in.get();
    if (c == EOF || c == '\n') return;  // a line of only whitespace ends PCL's header
    std::string word;  // the first word, up to the longest keyword's length
    while (c != EOF && c != '\n' && !is_blank(c) && word.size() < 9) {
      word.push_back(static_cast<char>(c));
      c = in.get();
    }
    if (word.front() == '#') {  // a comment: PCL skips the line and reads on
      if (c != '\n') in.ignore(std::numeric_limits<std::streamsize>::max(), '\n');
      continue;
    }
    for (const std::string_view k : kKeywords)
      if (std::string_view(word).substr(0, k.size()) == k)
        fail(path, "PCD data line " + std::to_string(line_no) + " after the DATA line begins with the header keyword " +
                       std::string(k) + ", which PCL's reader would take as more header and so misread the file (corrupt data?)");
    return;  // the first line PCL does not take as header: the data begins here
  }
}

void check_pcd_ascii_body(const std::string& path, const PcdHeader& h, std::uint64_t file_size) {
  const std::string body = read_bytes(path, h.data_offset, file_size - h.data_offset);
  std::uint64_t tokens_per_line = 0;
  std::vector<std::uint64_t> xyz_token(3);
  for (std::size_t i = 0; i < h.fields.size(); ++i) {
    for (int k = 0; k < 3; ++k)
      if (static_cast<int>(i) == h.xyz[k]) xyz_token[k] = tokens_per_line;
    tokens_per_line += h.fields[i].count;
  }
  std::uint64_t rows = 0;
  std::uint64_t line_no = 0;
  const char* names[3] = {"x", "y", "z"};
  for_each_line(body, 0, [&](std::string_view line, std::size_t, bool) {
    ++line_no;
    if (line.empty()) return true;  // PCL skips empty lines
    const auto tok = split_ws(line);
    const std::string where = "PCD ascii data line " + std::to_string(line_no);
    if (tok.empty()) fail(path, where + " is blank");
    if (rows >= h.points)
      fail(path, "PCD ascii data has more lines than the declared POINTS " + std::to_string(h.points));
    if (tok.size() != tokens_per_line)
      fail(path, where + " has " + std::to_string(tok.size()) + " values, the header declares " +
                     std::to_string(tokens_per_line));
    for (int k = 0; k < 3; ++k) {
      double v;
      const auto& t = tok[xyz_token[k]];
      const bool is_float = h.fields[h.xyz[k]].type == 'F';
      std::uint64_t u;
      const bool ok = is_float ? parse_real(t, v)
                               : (parse_uint(t.front() == '-' ? t.substr(1) : t, u));
      if (!ok) fail(path, where + ": " + names[k] + " value " + shown(t) + " is not a number");
    }
    ++rows;
    return true;
  });
  if (rows != h.points)
    fail(path, "PCD ascii data has " + std::to_string(rows) + " lines, the header declares POINTS " +
                   std::to_string(h.points) + " (truncated file?)");
}

void check_pcd_binary_body(const std::string& path, const PcdHeader& h, std::uint64_t file_size) {
  const std::uint64_t available = file_size - h.data_offset;
  if (h.encoding == PcdEncoding::Binary) {
    const std::uint64_t need = h.points * h.point_size;
    if (available < need)
      fail(path, "PCD binary data is truncated: " + std::to_string(h.points) + " points of " +
                     std::to_string(h.point_size) + " bytes need " + std::to_string(need) + " bytes, the file has " +
                     std::to_string(available));
    return;
  }
  if (available < 8)
    fail(path, "PCD binary_compressed data is truncated: no room for its 8-byte size block");
  const std::string sizes = read_bytes(path, h.data_offset, 8);
  std::uint32_t compressed = 0, uncompressed = 0;
  std::memcpy(&compressed, sizes.data(), 4);
  std::memcpy(&uncompressed, sizes.data() + 4, 4);
  const std::uint64_t need = h.points * h.point_size;
  if (uncompressed != need)
    fail(path, "PCD binary_compressed block says " + std::to_string(uncompressed) +
                   " uncompressed bytes, but POINTS and the fields need " + std::to_string(need) + " (corrupt file?)");
  if (compressed == 0 || compressed > available - 8)
    fail(path, "PCD binary_compressed data is truncated: the block says " + std::to_string(compressed) +
                   " compressed bytes, the file has " + std::to_string(available - 8));
}

// ------------------------------------------------------------------ PLY header

struct PlyProperty {
  std::string name;
  std::uint64_t size = 0;  // [bytes] scalar size; 0 for a list
  bool is_list = false;
  bool is_float = false;
};

struct PlyElement {
  std::string name;
  std::uint64_t count = 0;
  std::vector<PlyProperty> props;
  bool has_list() const {
    return std::any_of(props.begin(), props.end(), [](const PlyProperty& p) { return p.is_list; });
  }
  std::uint64_t record_size() const {
    std::uint64_t s = 0;
    for (const auto& p : props) s += p.size;
    return s;
  }
};

std::uint64_t ply_type_size(std::string_view t, bool& is_float) {
  is_float = (t == "float" || t == "float32" || t == "double" || t == "float64");
  if (t == "char" || t == "uchar" || t == "int8" || t == "uint8") return 1;
  if (t == "short" || t == "ushort" || t == "int16" || t == "uint16") return 2;
  if (t == "int" || t == "uint" || t == "int32" || t == "uint32" || t == "float" || t == "float32") return 4;
  if (t == "double" || t == "float64") return 8;
  return 0;
}

void check_ply(const std::string& path, std::uint64_t file_size, std::uint64_t& vertices) {
  const std::string head = read_bytes(path, 0, std::min<std::uint64_t>(file_size, kMaxHeaderBytes));
  std::vector<PlyElement> elements;
  std::string format;
  std::uint64_t data_offset = 0;
  bool ended = false;
  int line_no = 0;
  auto bad = [&](const std::string& what) { fail(path, "PLY header line " + std::to_string(line_no) + ": " + what); };
  for_each_line(head, 0, [&](std::string_view line, std::size_t next, bool has_nl) {
    ++line_no;
    if (!has_nl) bad("header ends before end_header (truncated header?)");
    const auto tok = split_ws(line);
    if (line_no == 1) {
      if (tok.size() != 1 || tok[0] != "ply") bad("a PLY file starts with 'ply', got " + shown(line));
      return true;
    }
    if (tok.empty()) return true;
    if (tok[0] == "comment" || tok[0] == "obj_info") return true;
    if (tok[0] == "format") {
      if (tok.size() != 3 || (tok[1] != "ascii" && tok[1] != "binary_little_endian" && tok[1] != "binary_big_endian"))
        bad("format must be ascii, binary_little_endian or binary_big_endian (version 1.0), got " + shown(line));
      format = std::string(tok[1]);
    } else if (tok[0] == "element") {
      std::uint64_t n = 0;
      if (tok.size() != 3 || !parse_uint(tok[2], n) || n > kMaxPoints) bad("element needs a name and a count, got " + shown(line));
      elements.push_back({std::string(tok[1]), n, {}});
    } else if (tok[0] == "property") {
      if (elements.empty()) bad("property before any element");
      PlyProperty p;
      bool f = false;
      if (tok.size() == 5 && tok[1] == "list") {
        if (ply_type_size(tok[2], f) == 0 || ply_type_size(tok[3], f) == 0) bad("unknown list type in " + shown(line));
        p.is_list = true;
        p.name = std::string(tok[4]);
      } else if (tok.size() == 3) {
        p.size = ply_type_size(tok[1], p.is_float);
        if (p.size == 0) bad("unknown property type " + shown(tok[1]));
        p.name = std::string(tok[2]);
      } else {
        bad("malformed property line " + shown(line));
      }
      elements.back().props.push_back(p);
    } else if (tok[0] == "end_header") {
      data_offset = next;
      ended = true;
      return false;
    } else {
      bad("unknown PLY header keyword " + shown(tok[0]));
    }
    return true;
  });
  if (!ended) fail(path, "PLY header has no end_header line (truncated or not a PLY file)");
  if (format.empty()) fail(path, "PLY header has no format line");
  std::size_t vi = elements.size();
  for (std::size_t i = 0; i < elements.size(); ++i)
    if (elements[i].name == "vertex") vi = i;
  if (vi == elements.size()) fail(path, "PLY header has no 'vertex' element");
  const PlyElement& v = elements[vi];
  std::vector<std::size_t> xyz(3, v.props.size());
  const char* names[3] = {"x", "y", "z"};
  for (int k = 0; k < 3; ++k) {
    for (std::size_t i = 0; i < v.props.size(); ++i)
      if (v.props[i].name == names[k]) xyz[k] = i;
    if (xyz[k] == v.props.size()) fail(path, std::string("PLY vertex element has no '") + names[k] + "' property");
    if (v.props[xyz[k]].is_list) fail(path, std::string("PLY vertex property '") + names[k] + "' is a list");
  }
  for (const auto& q : v.props)  // PCL's PLY reader asserts (aborts) on a list property of the vertex
    if (q.is_list) fail(path, "PLY vertex property '" + q.name + "' is a list; vertex list properties are not supported");
  vertices = v.count;
  if (v.count == 0) return;
  bool fixed = true;  // all records up to and including the vertices have a fixed size
  std::uint64_t need = 0, lines_before = 0;
  for (std::size_t i = 0; i <= vi; ++i) {
    fixed = fixed && !elements[i].has_list();
    need += elements[i].count * elements[i].record_size();
    if (i < vi) lines_before += elements[i].count;
  }
  const std::uint64_t available = file_size - data_offset;
  if (format != "ascii") {
    if (fixed && available < need)
      fail(path, "PLY binary data is truncated: " + std::to_string(v.count) + " vertices need " +
                     std::to_string(need) + " bytes, the file has " + std::to_string(available));
    return;
  }
  // ascii: one element record per line.  Check the vertex lines' values.
  const std::string body = read_bytes(path, data_offset, available);
  std::uint64_t line_idx = 0, rows = 0;
  for_each_line(body, 0, [&](std::string_view line, std::size_t, bool) {
    const auto tok = split_ws(line);
    if (tok.empty()) return true;
    ++line_idx;
    if (line_idx <= lines_before) return true;
    const std::string where = "PLY ascii vertex " + std::to_string(rows);
    if (!v.has_list() && tok.size() != v.props.size())
      fail(path, where + " has " + std::to_string(tok.size()) + " values, the header declares " +
                     std::to_string(v.props.size()));
    for (int k = 0; k < 3; ++k) {
      double d;
      if (xyz[k] >= tok.size()) fail(path, where + " has too few values");
      if (!parse_real(tok[xyz[k]], d))
        fail(path, where + ": " + names[k] + " value " + shown(tok[xyz[k]]) + " is not a number");
    }
    ++rows;
    return rows < v.count;
  });
  if (rows != v.count)
    fail(path, "PLY ascii data has " + std::to_string(rows) + " vertex lines, the header declares " +
                   std::to_string(v.count) + " (truncated file?)");
}

// ------------------------------------------------------------------ writers

pcl::PCLPointCloud2 make_blob(const Eigen::Ref<const Points3>& points, CloudPrecision precision) {
  pcl::PCLPointCloud2 blob;
  const bool f64 = precision == CloudPrecision::Float64;
  const std::uint32_t sz = f64 ? 8 : 4;
  const char* names[3] = {"x", "y", "z"};
  for (int k = 0; k < 3; ++k) {
    pcl::PCLPointField f;
    f.name = names[k];
    f.offset = static_cast<std::uint32_t>(k) * sz;
    f.datatype = f64 ? pcl::PCLPointField::FLOAT64 : pcl::PCLPointField::FLOAT32;
    f.count = 1;
    blob.fields.push_back(f);
  }
  const auto n = static_cast<std::uint64_t>(points.rows());
  blob.width = static_cast<std::uint32_t>(n);
  blob.height = 1;
  blob.point_step = 3 * sz;
  blob.row_step = static_cast<std::uint32_t>(n * blob.point_step);
  blob.is_dense = points.allFinite();
  blob.is_bigendian = false;
  blob.data.resize(n * blob.point_step);
  std::uint8_t* out = blob.data.data();
  for (std::uint64_t i = 0; i < n; ++i)
    for (int k = 0; k < 3; ++k) {
      const double v = points(static_cast<Eigen::Index>(i), k);
      if (f64) {
        std::memcpy(out, &v, 8);
      } else {
        const float fv = static_cast<float>(v);
        std::memcpy(out, &fv, 4);
      }
      out += sz;
    }
  return blob;
}

void check_writable(const std::string& path, const Eigen::Ref<const Points3>& points) {
  if (path.empty()) throw std::invalid_argument("cloud file path is empty");
  if (static_cast<std::uint64_t>(points.rows()) > std::numeric_limits<std::uint32_t>::max() / 24)
    fail(path, "too many points for one PCD/PLY file: " + std::to_string(points.rows()));
  const fs::path p(path);
  std::error_code ec;
  if (fs::is_directory(p, ec)) fail(path, "is a directory, not a file");
  const fs::path parent = p.has_parent_path() ? p.parent_path() : fs::path(".");
  if (!fs::is_directory(parent, ec)) fail(path, "cannot be written: directory '" + parent.string() + "' does not exist");
}

void write_text(const std::string& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) fail(path, "cannot be opened for writing");
  out.write(text.data(), static_cast<std::streamsize>(text.size()));
  if (!out) fail(path, "write failed");
}

template <typename T>
void append_number(std::string& s, T v) {
  char buf[64];
  auto [ptr, ec] = std::to_chars(buf, buf + sizeof buf, v);  // shortest round-trip form
  (void)ec;
  s.append(buf, ptr);
}

bool little_endian_host() {
  const std::uint16_t one = 1;
  std::uint8_t b;
  std::memcpy(&b, &one, 1);
  return b == 1;
}

}  // namespace

// ------------------------------------------------------------------ public API

Points3 read_pcd(const std::string& path) {
  const std::uint64_t file_size = check_regular_file(path);
  const std::string head = read_bytes(path, 0, std::min<std::uint64_t>(file_size, kMaxHeaderBytes));
  const PcdHeader h = parse_pcd_header(path, head, file_size);
  if (h.points == 0) return Points3(0, 3);
  if (h.points > kMaxPoints / std::max<std::uint64_t>(h.point_size, 1))
    fail(path, "PCD declares an impossible size: POINTS " + std::to_string(h.points));
  check_no_header_after_data(path, h);
  if (h.encoding == PcdEncoding::Ascii)
    check_pcd_ascii_body(path, h, file_size);
  else
    check_pcd_binary_body(path, h, file_size);
  pcl::PCLPointCloud2 blob;
  int rc = -1;
  try {
    const detail::QuietPcl quiet_pcl;
    pcl::PCDReader reader;
    rc = reader.read(path, blob);
  } catch (const std::exception& e) {
    fail(path, std::string("PCL's PCD reader failed: ") + e.what());
  }
  if (rc < 0) fail(path, "PCL's PCD reader rejected the data (corrupt body?), code " + std::to_string(rc));
  return blob_to_points(path, blob, h.points);
}

Points3 read_ply(const std::string& path) {
  const std::uint64_t file_size = check_regular_file(path);
  std::uint64_t vertices = 0;
  check_ply(path, file_size, vertices);
  if (vertices == 0) return Points3(0, 3);
  pcl::PCLPointCloud2 blob;
  int rc = -1;
  try {
    const detail::QuietPcl quiet_pcl;
    pcl::PLYReader reader;
    rc = reader.read(path, blob);
  } catch (const std::exception& e) {
    fail(path, std::string("PCL's PLY reader failed: ") + e.what());
  }
  if (rc < 0) fail(path, "PCL's PLY reader rejected the data (corrupt body?), code " + std::to_string(rc));
  return blob_to_points(path, blob, vertices);
}

Points3 read_cloud(const std::string& path) {
  const std::string ext = lower(fs::path(path).extension().string());
  if (ext == ".pcd") return read_pcd(path);
  if (ext == ".ply") return read_ply(path);
  fail(path, "unsupported extension " + shown(ext) + " (the C++ reader handles .pcd and .ply)");
}

void write_pcd(const std::string& path, const Eigen::Ref<const Points3>& points, PcdEncoding encoding,
               CloudPrecision precision) {
  check_writable(path, points);
  const char* data_kind = encoding == PcdEncoding::Ascii    ? "ascii"
                          : encoding == PcdEncoding::Binary ? "binary"
                                                            : "binary_compressed";
  if (points.rows() == 0) {
    // PCL refuses to write an empty cloud; an empty cloud is still a valid file.
    const bool f64 = precision == CloudPrecision::Float64;
    std::string text = "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z\n";
    text += f64 ? "SIZE 8 8 8\n" : "SIZE 4 4 4\n";
    text += "TYPE F F F\nCOUNT 1 1 1\nWIDTH 0\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 0\nDATA ";
    text += data_kind;
    text += "\n";
    write_text(path, text);
    return;
  }
  const pcl::PCLPointCloud2 blob = make_blob(points, precision);
  int rc = -1;
  try {
    const detail::QuietPcl quiet_pcl;
    pcl::PCDWriter writer;
    const Eigen::Vector4f origin = Eigen::Vector4f::Zero();
    const Eigen::Quaternionf orient = Eigen::Quaternionf::Identity();
    if (encoding == PcdEncoding::Ascii)
      rc = writer.writeASCII(path, blob, origin, orient, precision == CloudPrecision::Float64 ? 17 : 9);
    else if (encoding == PcdEncoding::Binary)
      rc = writer.writeBinary(path, blob, origin, orient);
    else
      rc = writer.writeBinaryCompressed(path, blob, origin, orient);
  } catch (const std::exception& e) {
    fail(path, std::string("PCL's PCD writer failed: ") + e.what());
  }
  if (rc < 0) fail(path, std::string("PCL's PCD writer failed (") + data_kind + "), code " + std::to_string(rc));
}

void write_ply(const std::string& path, const Eigen::Ref<const Points3>& points, bool binary,
               CloudPrecision precision) {
  check_writable(path, points);
  // Written directly: PCL's PLYWriter adds a camera or range_grid element
  // that other tools stumble over.  The result is read back through PCL.
  const bool f64 = precision == CloudPrecision::Float64;
  const char* type = f64 ? "double" : "float";
  std::string text = "ply\nformat ";
  text += binary ? "binary_little_endian" : "ascii";
  text += " 1.0\ncomment written by mmnav\nelement vertex " + std::to_string(points.rows()) + "\n";
  for (const char* n : {"x", "y", "z"}) text += std::string("property ") + type + " " + n + "\n";
  text += "end_header\n";
  const auto n = static_cast<std::size_t>(points.rows());
  if (binary) {
    const std::size_t sz = f64 ? 8 : 4;
    const std::size_t start = text.size();
    text.resize(start + n * 3 * sz);
    char* out = text.data() + start;
    const bool swap = !little_endian_host();
    for (std::size_t i = 0; i < n; ++i)
      for (int k = 0; k < 3; ++k) {
        unsigned char bytes[8];
        const double v = points(static_cast<Eigen::Index>(i), k);
        if (f64) {
          std::memcpy(bytes, &v, 8);
        } else {
          const float fv = static_cast<float>(v);
          std::memcpy(bytes, &fv, 4);
        }
        if (swap) std::reverse(bytes, bytes + sz);
        std::memcpy(out, bytes, sz);
        out += sz;
      }
  } else {
    text.reserve(text.size() + n * 3 * (f64 ? 25 : 16));
    for (std::size_t i = 0; i < n; ++i) {
      for (int k = 0; k < 3; ++k) {
        const double v = points(static_cast<Eigen::Index>(i), k);
        if (k) text += ' ';
        if (f64) append_number(text, v);
        else append_number(text, static_cast<float>(v));
      }
      text += '\n';
    }
  }
  write_text(path, text);
}

}  // namespace mmnav
