#include "update_source.hpp"

#include "transport.hpp"

namespace kinespec::stream {

UpdateSource::UpdateSource(const UpdateSourceOptions& o) {
  if (!o.nats_url.empty()) {
    nats_ = std::make_unique<nats::Connection>(o.nats_url, o.client_name, o.nats_credentials);
    reader_ = std::make_unique<nats::UpdateReader>(*nats_);
    return;
  }
  sub_.set(zmq::sockopt::subscribe, "f/" + o.stream_prefix);
  sub_.set(zmq::sockopt::subscribe, "status");
  sub_.set(zmq::sockopt::rcvhwm, o.rcvhwm);
  if (o.rcvbuf >= 0) sub_.set(zmq::sockopt::rcvbuf, o.rcvbuf);
  sub_.set(zmq::sockopt::linger, 0);
  make_curve_client(sub_, o.curve);
  connect_socket(sub_, o.endpoint);
}

UpdateSource::~UpdateSource() = default;

bool UpdateSource::next(bool first, std::chrono::milliseconds wait, std::string_view& topic,
                        std::string_view& body) {
  if (reader_) {
    if (!reader_->next(topic_s_, body_s_, first ? wait : std::chrono::milliseconds(0)))
      return false;
    topic = topic_s_;
    body = body_s_;
    return true;
  }
  if (first) {
    zmq::pollitem_t item{sub_.handle(), 0, ZMQ_POLLIN, 0};
    try {
      if (zmq::poll(&item, 1, wait) <= 0) return false;
    } catch (const zmq::error_t&) {  // (EINTR: a signal asking the reader to stop)
      return false;
    }
  }
  while (sub_.recv(topic_msg_, zmq::recv_flags::dontwait)) {
    if (!topic_msg_.more() || !sub_.recv(body_msg_, zmq::recv_flags::none)) continue;
    topic = std::string_view(static_cast<const char*>(topic_msg_.data()), topic_msg_.size());
    body = std::string_view(static_cast<const char*>(body_msg_.data()), body_msg_.size());
    return true;
  }
  return false;
}

}  // namespace kinespec::stream
