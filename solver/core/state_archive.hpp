#pragma once
/// A flat binary archive of a run's state (checkpoint and resume). The solver writes
/// into a byte string and reads from one; files are the server's business. Values are copied
/// as their bytes: a checkpoint is read back by the same build on the same machine kind only
/// (the server refuses a checkpoint of another solver version). Sections are tagged, so that a
/// reader that expects another layout stops with CheckpointError instead of reading garbage.
#include <cstdint>
#include <cstring>
#include <map>
#include <stdexcept>
#include <string>
#include <string_view>
#include <type_traits>
#include <utility>
#include <vector>

#include "solver/vec.hpp"

namespace pelletdem::solver {

/// A checkpoint that does not fit the world it is loaded into (truncated, other layout, other
/// set-up). The caller starts the run from the beginning instead.
class CheckpointError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// Types copied as their bytes: trivially copyable ones and Eigen's fixed-size vectors,
/// matrices and quaternions (plain arrays of doubles, not trivially copyable by the trait).
/// Plain aggregates of those (a contact record, a pair of indices) opt in by specializing.
template <class T>
struct ArchivedAsBytes
    : std::bool_constant<std::is_trivially_copyable_v<T> || std::is_same_v<T, Vec3> ||
                         std::is_same_v<T, Mat3> || std::is_same_v<T, Quat> ||
                         std::is_same_v<T, Eigen::Vector4d>> {};
template <class A, class B>
struct ArchivedAsBytes<std::pair<A, B>>
    : std::bool_constant<ArchivedAsBytes<A>::value && ArchivedAsBytes<B>::value> {};
template <class T>
inline constexpr bool kArchivedAsBytes = ArchivedAsBytes<T>::value;

class StateWriter {
 public:
  /// A section marker checked by StateReader::section.
  void section(std::string_view name) { text(name); }
  template <class T>
  void value(const T& v) {
    static_assert(kArchivedAsBytes<T>, "archive only plain values");
    const auto* p = reinterpret_cast<const char*>(&v);
    bytes_.append(p, sizeof(T));
  }
  template <class T>
  void values(const std::vector<T>& v) {
    static_assert(kArchivedAsBytes<T>, "archive only vectors of plain values");
    length(v);
    if (!v.empty()) bytes_.append(reinterpret_cast<const char*>(v.data()), v.size() * sizeof(T));
  }
  void text(std::string_view s) {
    value(static_cast<std::uint64_t>(s.size()));
    bytes_.append(s.data(), s.size());
  }
  // named: the name is for StateDigest (the bytes do not carry it)
  template <class T>
  void value(std::string_view, const T& v) {
    value(v);
  }
  template <class T>
  void values(std::string_view, const std::vector<T>& v) {
    values(v);
  }
  /// An array of per-step outputs whose unused entries hold no value (StateDigest skips it).
  template <class T>
  void scratchValues(std::string_view, const std::vector<T>& v) {
    values(v);
  }
  // the same calls as StateReader's, for code that archives in both directions
  template <class T>
  void length(const std::vector<T>& v) {
    value(static_cast<std::uint64_t>(v.size()));
  }
  void texts(const std::vector<std::string>& v) {
    length(v);
    for (const auto& s : v) text(s);
  }
  void entries(const std::map<std::string, double>& m) {
    value(static_cast<std::uint64_t>(m.size()));
    for (const auto& [k, x] : m) {
      text(k);
      value(x);
    }
  }
  [[nodiscard]] const std::string& bytes() const { return bytes_; }
  std::string take() { return std::move(bytes_); }

 private:
  std::string bytes_;
};

class StateReader {
 public:
  explicit StateReader(std::string_view bytes) : p_(bytes.data()), end_(bytes.data() + bytes.size()) {}
  void section(std::string_view name) {
    if (text() != name) throw CheckpointError("checkpoint layout differs at section '" + std::string(name) + "'");
  }
  template <class T>
  void value(T& v) {
    static_assert(kArchivedAsBytes<T>, "archive only plain values");
    need(sizeof(T));
    std::memcpy(reinterpret_cast<void*>(&v), p_, sizeof(T));
    p_ += sizeof(T);
  }
  template <class T>
  void value(std::string_view, T& v) {
    value(v);
  }
  template <class T>
  void values(std::string_view, std::vector<T>& v) {
    values(v);
  }
  template <class T>
  void scratchValues(std::string_view, std::vector<T>& v) {
    values(v);
  }
  template <class T>
  [[nodiscard]] T get() {
    T v{};
    value(v);
    return v;
  }
  template <class T>
  void values(std::vector<T>& v) {
    static_assert(kArchivedAsBytes<T>, "archive only vectors of plain values");
    const auto n = get<std::uint64_t>();
    if (n > static_cast<std::uint64_t>(end_ - p_) / (sizeof(T) ? sizeof(T) : 1))
      throw CheckpointError("checkpoint truncated (a vector of " + std::to_string(n) + " elements)");
    v.resize(n);
    if (n) std::memcpy(reinterpret_cast<void*>(v.data()), p_, n * sizeof(T));
    p_ += n * sizeof(T);
  }
  std::string text() {
    const auto n = get<std::uint64_t>();
    need(n);
    std::string s(p_, n);
    p_ += n;
    return s;
  }
  /// Resizes `v` to the saved length (its elements follow, archived one by one).
  template <class T>
  void length(std::vector<T>& v) {
    const auto n = get<std::uint64_t>();
    need(n);  // every element takes at least a byte
    v.resize(n);
  }
  void texts(std::vector<std::string>& v) {
    length(v);
    for (auto& s : v) s = text();
  }
  void entries(std::map<std::string, double>& m) {
    m.clear();
    const auto n = get<std::uint64_t>();
    for (std::uint64_t i = 0; i < n; ++i) {
      std::string k = text();
      m[std::move(k)] = get<double>();
    }
  }
  /// Throws unless `value` equals what the checkpoint holds (`what` names it).
  template <class T>
  void expect(const T& value, const char* what) {
    if (get<T>() != value) throw CheckpointError(std::string("checkpoint does not match this run: ") + what);
  }
  [[nodiscard]] bool atEnd() const { return p_ == end_; }

 private:
  void need(std::uint64_t n) const {
    if (n > static_cast<std::uint64_t>(end_ - p_)) throw CheckpointError("checkpoint truncated");
  }
  const char* p_;
  const char* end_;
};

/// Types whose bytes are their value, with no padding (so a digest of them is a digest of the
/// value): numbers, enums, Eigen's fixed-size types, pairs of those without a gap. Records
/// opt in by specializing (after checking their size, see WallContact).
template <class T>
struct DigestedAsBytes
    : std::bool_constant<std::is_arithmetic_v<T> || std::is_enum_v<T> || std::is_same_v<T, Vec3> ||
                         std::is_same_v<T, Mat3> || std::is_same_v<T, Quat> || std::is_same_v<T, Eigen::Vector4d>> {};
template <class A, class B>
struct DigestedAsBytes<std::pair<A, B>>
    : std::bool_constant<DigestedAsBytes<A>::value && DigestedAsBytes<B>::value &&
                         sizeof(std::pair<A, B>) == sizeof(A) + sizeof(B)> {};

/// The archive's third direction: one 64-bit FNV-1a hash per named item ("spheres.velocity"),
/// in the archive's order, so that two states compare item by item and a difference names the
/// array that moved (the golden tests). Items of a type with padding (DigestedAsBytes false)
/// and scratch arrays are listed with `digested` false and hash 0: their bytes are not all value.
class StateDigest {
 public:
  struct Item {
    std::string name;
    std::uint64_t hash = 0;
    std::uint64_t count = 0;  ///< elements (1 for a value)
    bool digested = true;
  };
  void section(std::string_view) {}  // (the names carry their section)
  template <class T>
  void value(std::string_view name, const T& v) {
    add<T>(name, &v, 1);
  }
  template <class T>
  void values(std::string_view name, const std::vector<T>& v) {
    add<T>(name, v.data(), v.size());
  }
  /// Listed, not hashed: its unused entries are not state.
  template <class T>
  void scratchValues(std::string_view name, const std::vector<T>& v) {
    items_.push_back({std::string(name), 0, v.size(), false});
  }
  [[nodiscard]] const std::vector<Item>& items() const { return items_; }

 private:
  template <class T>
  void add(std::string_view name, const T* data, std::size_t n) {
    Item it;
    it.name = std::string(name);
    it.count = n;
    if constexpr (DigestedAsBytes<T>::value) {
      std::uint64_t h = 0xcbf29ce484222325ull;
      const auto* p = reinterpret_cast<const unsigned char*>(data);
      for (std::size_t k = 0; k < n * sizeof(T); ++k) h = (h ^ p[k]) * 0x100000001b3ull;
      it.hash = h;
    } else {
      it.digested = false;
    }
    items_.push_back(std::move(it));
  }
  std::vector<Item> items_;
};

}  // namespace pelletdem::solver
