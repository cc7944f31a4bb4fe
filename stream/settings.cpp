#include "settings.hpp"

#include <cmath>
#include <nlohmann/json.hpp>
#include <sstream>
#include <stdexcept>
#include <type_traits>

namespace kinespec::stream {

void PipelineSettings::validate() const {
  auto bad = [](const std::string& w) { throw std::invalid_argument(w); };
  if (order < 1 || order > 10) bad("order = " + std::to_string(order) + " is outside 1..10");
  if (!(cutoff_hz > 0)) bad("cutoff_hz = " + std::to_string(cutoff_hz) + " must be > 0");
  if (!(window_s > 0 && window_s <= 60))
    bad("window_s = " + std::to_string(window_s) + " is outside (0, 60]");
  if (hop_frames < 1 || hop_frames > 100000)
    bad("hop_frames = " + std::to_string(hop_frames) + " is outside 1..100000");
  if (!(weights.k1 >= 0 && weights.k2 >= 0 && std::isfinite(weights.k1) &&
        std::isfinite(weights.k2)))
    bad("k1, k2 must be finite and >= 0");
  if (!(max_bridge_s >= 0 && max_bridge_s <= 10))
    bad("max_bridge_s = " + std::to_string(max_bridge_s) + " is outside [0, 10]");
  if (!(min_fill > 0 && min_fill <= 1))
    bad("min_fill = " + std::to_string(min_fill) + " is outside (0, 1]");
}

std::size_t PipelineSettings::window_frames(double rate_hz) const {
  return std::max<std::size_t>(2, static_cast<std::size_t>(std::llround(window_s * rate_hz)));
}

namespace {
template <class T>
std::string text_of(const T& v) {
  if constexpr (std::is_same_v<T, dsp::FilterKind>) {
    return std::string(dsp::to_string(v));
  } else {
    std::ostringstream os;
    os << v;
    return os.str();
  }
}
}  // namespace

std::string differences(const PipelineSettings& mine, const PipelineSettings& theirs) {
  std::string out;
  PipelineSettings t = theirs;  // (for_each_field on both, in step)
  std::vector<std::string> theirs_text;
  for_each_field(t, [&](const char*, auto& v, bool) { theirs_text.push_back(text_of(v)); });
  std::size_t k = 0;
  PipelineSettings m = mine;
  for_each_field(m, [&](const char* name, auto& v, bool bound) {
    const std::string& other = theirs_text[k++];
    const std::string here = text_of(v);
    const bool ripple = std::string_view(name) == "ripple_db";
    if (!bound || here == other) return;
    if (ripple && mine.filter != dsp::FilterKind::chebyshev1) return;  // (no ripple there)
    out += (out.empty() ? "" : "; ") + std::string(name) + " is " + here + " here but " + other +
           " in the model";
  });
  return out;
}

void to_json(nlohmann::json& j, const PipelineSettings& s) {
  j = nlohmann::json::object();
  PipelineSettings c = s;
  for_each_field(c, [&](const char* name, auto& v, bool) {
    if constexpr (std::is_same_v<std::decay_t<decltype(v)>, dsp::FilterKind>)
      j[name] = dsp::to_string(v);
    else
      j[name] = v;
  });
}

PipelineSettings settings_from_json(const nlohmann::json& j) {
  if (!j.is_object()) throw std::invalid_argument("settings: not an object");
  PipelineSettings s;
  for_each_field(s, [&](const char* name, auto& v, bool) {
    using T = std::decay_t<decltype(v)>;
    const auto it = j.find(name);
    if (it == j.end()) {
      if (std::string_view(name) == "max_bridge_s") return;  // (files before 0.2.0: the default)
      throw std::invalid_argument(std::string("settings: no ") + name);
    }
    if constexpr (std::is_same_v<T, dsp::FilterKind>) {
      if (!it->is_string()) throw std::invalid_argument(std::string("settings: ") + name + " is not a name");
      v = dsp::parse_filter_kind(it->template get<std::string>());
    } else if constexpr (std::is_integral_v<T>) {
      if (!it->is_number_integer() || (std::is_unsigned_v<T> && it->template get<long long>() < 0))
        throw std::invalid_argument(std::string("settings: ") + name + " is not a whole number");
      v = it->template get<T>();
    } else {
      if (!it->is_number()) throw std::invalid_argument(std::string("settings: ") + name + " is not a number");
      v = it->template get<T>();
    }
  });
  s.validate();
  return s;
}

wire::PipelineSettings to_wire(const PipelineSettings& s) {
  wire::PipelineSettings m;
  m.set_filter(std::string(dsp::to_string(s.filter)));
  m.set_order(s.order);
  m.set_cutoff_hz(s.cutoff_hz);
  m.set_ripple_db(s.ripple_db);
  m.set_window_s(s.window_s);
  m.set_hop_frames(s.hop_frames);
  m.set_k1(s.weights.k1);
  m.set_k2(s.weights.k2);
  m.set_max_bridge_s(s.max_bridge_s);
  m.set_min_fill(s.min_fill);
  return m;
}

}  // namespace kinespec::stream
