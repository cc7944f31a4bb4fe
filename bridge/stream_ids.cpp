#include "stream_ids.hpp"

#include <cctype>
#include <random>

namespace kinespec::bridge {

std::string stream_id_of(const std::string& prefix, const std::string& name) {
  std::string id = prefix + name;
  for (char& ch : id)
    if (!(std::isalnum(static_cast<unsigned char>(ch)) || ch == '_' || ch == '.' || ch == ':' ||
          ch == '-'))
      ch = '_';
  if (id.size() > 64) id.resize(64);
  return id.empty() ? "skeleton" : id;
}

std::uint32_t random_session() {
  std::random_device rd;
  return rd();
}

}  // namespace kinespec::bridge
